"""Finger: the URDF against DESIGN.md's closed form, joint order and limits; a second (planar) chain; errors."""

from __future__ import annotations

import math

import pytest
import torch

from conftest import PLANAR_URDF, planar_closed_form, random_q, shadow_closed_form
from cortex_ik.kinematics import DEFAULT_URDF, Finger


def test_shadow_fk_matches_closed_form_at_1000_configurations(finger64):
    q = random_q(finger64, 2000, seed=1)
    err = (finger64.fk(q) - shadow_closed_form(q)).abs().max()
    assert err < 1e-9


def test_shadow_joint_order_and_limits(finger64):
    assert finger64.joint_names == ["rh_FFJ4", "rh_FFJ3", "rh_FFJ2", "rh_FFJ1"]
    deg = torch.tensor([[-20, -15, 0, 0], [20, 90, 90, 90]], dtype=torch.float64) * math.pi / 180
    torch.testing.assert_close(finger64.lower, deg[0], atol=1e-6, rtol=0)
    torch.testing.assert_close(finger64.upper, deg[1], atol=1e-6, rtol=0)


def test_start_posture_fingertip_is_p0(finger64):
    q0 = torch.tensor([0.0, 10.0, 60.0, 30.0], dtype=torch.float64).deg2rad()
    torch.testing.assert_close(finger64.fk(q0), torch.tensor([0.033, -0.05691, 0.14335], dtype=torch.float64),
                               atol=1e-5, rtol=0)


def test_outstretched_tip_is_the_singular_target(finger64):
    tip = finger64.fk(torch.zeros(4, dtype=torch.float64))
    torch.testing.assert_close(tip, torch.tensor([0.033, 0.0, 0.191], dtype=torch.float64), atol=1e-12, rtol=0)


@pytest.mark.parametrize("shape", [(4,), (7, 4), (2, 3, 4)])
def test_fk_and_jacobian_batch_shapes(finger64, shape):
    q = torch.zeros(shape, dtype=torch.float64)
    assert finger64.fk(q).shape == (*shape[:-1], 3)
    assert finger64.jacobian(q).shape == (*shape[:-1], 3, 4)


def test_jacobian_equals_autograd_of_fk(finger64):
    q = random_q(finger64, 5, seed=2)
    auto = torch.stack([torch.autograd.functional.jacobian(finger64.fk, qi) for qi in q])
    torch.testing.assert_close(finger64.jacobian(q), auto, atol=1e-12, rtol=0)


def test_planar_arm_fk_and_jacobian_match_analytic(planar64):
    assert planar64.joint_names == ["j1", "j2", "j3"]
    q = random_q(planar64, 1000, seed=3)
    assert (planar64.fk(q) - planar_closed_form(q)).abs().max() < 1e-12
    auto = torch.autograd.functional.jacobian(lambda v: planar_closed_form(v).sum(0), q).permute(1, 0, 2)
    torch.testing.assert_close(planar64.jacobian(q), auto, atol=1e-12, rtol=0)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_dtype_follows_module_and_to_moves_the_chain(dtype):
    finger = Finger().to(dtype=dtype)
    q = torch.zeros(3, 4)
    assert finger.fk(q).dtype == dtype
    assert finger.jacobian(q).dtype == dtype
    assert finger.lower.dtype == dtype


def test_state_dict_holds_the_limits():
    sd = Finger().state_dict()
    assert set(sd) == {"lower", "upper"}


def test_integer_input_is_rejected_clearly(finger64):
    with pytest.raises(ValueError, match="q: expected a floating-point tensor"):
        finger64.fk(torch.zeros(2, 4, dtype=torch.long))


def test_wrong_last_dimension_is_rejected(finger64):
    with pytest.raises(ValueError, match=r"q: expected shape \(\.\.\., 4\).*got \(2, 3\)"):
        finger64.fk(torch.zeros(2, 3, dtype=torch.float64))


def test_missing_urdf_and_tip(tmp_path):
    with pytest.raises(ValueError, match="urdf: no such file"):
        Finger(tmp_path / "nope.urdf")
    with pytest.raises(ValueError, match="tip: link 'rh_nope' is not in"):
        Finger(DEFAULT_URDF, "rh_nope")


def test_malformed_urdf(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(ValueError, match="is not a valid URDF"):
        Finger(bad, "a")


def test_joint_without_limits_and_prismatic_joint(tmp_path):
    text = PLANAR_URDF.read_text()
    no_limit = tmp_path / "nolimit.urdf"
    no_limit.write_text(text.replace('<limit lower="-1.5" upper="1.5" effort="1" velocity="1"/>', ""))
    with pytest.raises(ValueError, match="joint 'j3' has no finite lower < upper limits"):
        Finger(no_limit, "tool")
    prismatic = tmp_path / "prismatic.urdf"
    prismatic.write_text(text.replace('<joint name="j2" type="revolute">', '<joint name="j2" type="prismatic">'))
    with pytest.raises(ValueError, match="joint 'j2' is prismatic"):
        Finger(prismatic, "tool")


def test_clamp_keeps_inside_limits(finger64):
    q = torch.full((4,), 10.0, dtype=torch.float64)
    torch.testing.assert_close(finger64.clamp(q), finger64.upper)
    torch.testing.assert_close(finger64.clamp(-q), finger64.lower)


def test_wheel_ships_the_default_urdf(tmp_path):
    """A non-editable install finds robots/shadow_ff.urdf inside the package."""
    import subprocess
    import sys
    import zipfile
    from pathlib import Path

    pytest.importorskip("setuptools")
    root = Path(__file__).resolve().parent.parent
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                           "-w", str(tmp_path), str(root)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    (wheel,) = tmp_path.glob("cortex_ik-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "cortex_ik/robots/shadow_ff.urdf" in names
    assert "cortex_ik/kinematics.py" in names
