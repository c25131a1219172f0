"""G corrected by a learned forward model, M = G + A⁺(I − A G): its residual is the product of G's and A's, it keeps
G's joint coordination, it is differentiable, a run measures it, and the scripts reach with it."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
import torch

from conftest import load_script
from cortex_ik.checkpoint import save_checkpoint
from cortex_ik.controllers import CorrectedController, damped_inverse
from cortex_ik.direct import DirectNet, PositionModel
from cortex_ik.kinematics import Finger
from cortex_ik.training import BabbleConfig, Trainer

F64 = torch.float64
EVAL = Path(__file__).resolve().parent.parent / "eval"


def load_eval(name: str):
    return load_script(EVAL / f"{name}.py", f"_test_corrected_{name}")


def _postures(finger: Finger, n: int, seed: int) -> torch.Tensor:
    """Postures in the central 80 % of every joint's range, away from the outstretched singularity."""
    gen = torch.Generator().manual_seed(seed)
    u = torch.rand(n, finger.n_joints, generator=gen, dtype=F64)
    return finger.lower + (0.1 + 0.8 * u) * (finger.upper - finger.lower)


def _random_gain(q: torch.Tensor, seed: int) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    return torch.randn(*q.shape, 3, generator=gen, dtype=F64) * 5.0  # (B, n, 3), rad/m: any G at all


@pytest.mark.parametrize("damping", [1e-9, 0.002])
def test_with_the_exact_jacobian_the_residual_is_the_product_of_the_two(damping):
    """A = J: J M − I = (J A⁺_λ − I)(I − J G) for any G, so with λ → 0 the corrected map is an exact inverse."""
    finger = Finger(dtype=F64)
    q = _postures(finger, 32, seed=1)
    jac = finger.jacobian(q)  # (B, 3, n)
    for gain in (_random_gain(q, seed=2), torch.zeros(*q.shape, 3, dtype=F64)):
        ctrl = CorrectedController(lambda _q, g=gain: g, lambda _q: jac, damping=damping)
        m = ctrl(q)
        eye = torch.eye(3, dtype=F64)
        expected = (jac @ damped_inverse(jac, damping) - eye) @ (eye - jac @ gain)
        torch.testing.assert_close(jac @ m - eye, expected, rtol=0, atol=1e-9)
        if damping < 1e-6:
            assert float((jac @ m - eye).norm(dim=(-2, -1)).max()) < 1e-6
        assert float((jac @ m - eye).norm(dim=(-2, -1)).mean()) < float((jac @ gain - eye).norm(dim=(-2, -1)).mean())


def test_the_joint_motion_that_moves_no_fingertip_is_gs():
    """(I − A⁺A) M = (I − A⁺A) G: the correction acts only in the fingertip's space (λ → 0)."""
    finger = Finger(dtype=F64)
    q = _postures(finger, 16, seed=3)
    jac, gain = finger.jacobian(q), _random_gain(q, seed=4)
    m = CorrectedController(lambda _q: gain, lambda _q: jac, damping=1e-9)(q)
    null = torch.eye(finger.n_joints, dtype=F64) - torch.linalg.pinv(jac) @ jac  # (B, n, n)
    torch.testing.assert_close(null @ m, null @ gain, rtol=0, atol=1e-8)
    assert float((null @ gain).norm()) > 1.0  # G has a null-space part to keep


def test_gradcheck_through_both_networks():
    finger = Finger(dtype=F64)
    gen = torch.Generator().manual_seed(0)
    net = DirectNet(finger.lower, finger.upper, n_basis=3, generator=gen, dtype=F64)
    model = PositionModel(finger.lower, finger.upper, n_basis=3, generator=gen, dtype=F64)
    with torch.no_grad():  # a nonzero map and model (fresh ones start at w = z = 0)
        for p in (net.w, net.z, model.w, model.z):
            p.normal_(generator=gen)
    ctrl = CorrectedController(net, model)
    q = _postures(finger, 2, seed=5).requires_grad_(True)
    assert torch.autograd.gradcheck(ctrl, (q,))


def test_bad_arguments_and_mismatched_models_are_named():
    finger = Finger(dtype=F64)
    net = DirectNet(finger.lower, finger.upper, n_basis=4, dtype=F64)
    with pytest.raises(ValueError, match="^forward_net: expected a DirectNet"):
        CorrectedController(net, "model")
    with pytest.raises(ValueError, match="^net: expected a DirectNet"):
        CorrectedController(None, net)
    with pytest.raises(ValueError, match="damping"):
        CorrectedController(net, net, damping=-1.0)
    five = torch.zeros(2, 3, 5, dtype=F64)
    with pytest.raises(ValueError, match=r"^forward_net: expected a model A of shape \(2, 3, 4\)") as err:
        CorrectedController(lambda q: torch.zeros(2, 4, 3, dtype=F64), lambda q: five)(torch.zeros(2, 4, dtype=F64))
    assert "\n" not in str(err.value)


@pytest.fixture(scope="module")
def hand_run(tmp_path_factory):
    trainer = Trainer(BabbleConfig(urdf="robots/shadow_hand.urdf", movements=2000, eval_points=1, n_basis=8,
                                   probe_size=16, forward_basis=32))
    trainer.run()
    path = tmp_path_factory.mktemp("corrected") / "checkpoint.pt"
    save_checkpoint(path, trainer)
    return trainer, path


def test_a_hand_run_measures_g_corrected_by_its_position_model(hand_run):
    trainer, _ = hand_run
    last = trainer.history[-1]
    assert last["corrected_reach_error_mm"].shape == last["reach_error_mm"].shape
    for tip, row in trainer.summary()["fingers"].items():
        final, corrected = row["final"], row["final"]["corrected"]
        assert corrected["inverse_error"] < 0.5 * final["inverse_error"], tip  # ‖JM − I‖ against ‖JG − I‖
        assert corrected["inverse_error"] <= final["forward"]["inverse_error"] + 0.02, tip
        assert "blind_error_mm_mean" in final["forward"] and "blind_error_mm_mean" not in corrected, tip
        assert corrected["reach_error_mm_max"] < 0.1, tip


def test_reach_and_starts_scripts_take_the_corrected_map(hand_run, tmp_path, capsys):
    trainer, path = hand_run
    targets = trainer.evaluator.targets[:, 0]  # the first finger's 18 targets
    rows = tmp_path / "t.csv"
    with rows.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["tip", "x", "y", "z"])
        w.writerows([["rh_fftip", *map(float, t)] for t in targets])
    out = tmp_path / "o.csv"
    reach_script = load_eval("reach")
    assert reach_script.cli(["--checkpoint", str(path), "--targets", str(rows), "--out", str(out),
                             "--controller", "corrected"]) == 0
    with out.open() as fh:
        errors = [float(r["error_mm"]) for r in csv.DictReader(fh)]
    assert len(errors) == 18 and max(errors) < 0.1
    starts = load_eval("starts")
    js = tmp_path / "s.json"
    assert starts.main(["--checkpoint", str(path), "--random", "0", "--controllers", "G,corrected",
                        "--json", str(js)]) == 0
    maps = {m["controller"]: m for m in json.loads(js.read_text())["maps"]}
    assert maps["G"]["from_g_deg"] is None
    for tip in trainer.hand.tips:
        assert maps["corrected"]["inverse_error"][tip] < 0.5 * maps["G"]["inverse_error"][tip], tip
        assert 0 <= maps["corrected"]["from_g_deg"][tip] < 90, tip
    assert "corrected" in capsys.readouterr().out


def test_starts_fixed_damping_is_the_loop_of_before(hand_run, tmp_path):
    """``--fixed-damping``: every reach of the table with the fixed λ (``reach(..., scale_damping=False)``)."""
    _, path = hand_run
    starts = load_eval("starts")
    out = {}
    for flag in ((), ("--fixed-damping",)):
        js = tmp_path / f"s{len(flag)}.json"
        assert starts.main(["--checkpoint", str(path), "--random", "1", "--controllers", "forward", *flag,
                            "--json", str(js)]) == 0
        out[bool(flag)] = json.loads(js.read_text())
    assert out[False]["scale_damping"] is True and out[True]["scale_damping"] is False
    open_loop = {k: out[k]["maps"][0]["open_loop_mm"] for k in out}
    assert open_loop[True] != open_loop[False]  # the open loop's slow commands are damped differently
    with pytest.raises(SystemExit):
        starts.main(["--checkpoint", str(path), "--fixed-damping=yes"])
