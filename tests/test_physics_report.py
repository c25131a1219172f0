"""eval/physics.py: the learned map beside the URDF and simulator baselines in MuJoCo physics, on the toy finger."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from conftest import DATA, load_script
from cortex_ik.checkpoint import save_checkpoint
from cortex_ik.training import BabbleConfig, Trainer

pytest.importorskip("mujoco")

REPO = DATA.parent.parent
physics = load_script(REPO / "eval" / "physics.py", "_test_eval_physics")
babble = load_script(REPO / "train" / "babble.py", "_test_train_babble_physics")
TOY = DATA / "toy_finger.xml"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def toy_urdf(path: Path) -> Path:
    """robots/shadow_ff.urdf under the toy finger's names (palm, J4..J1, fftip): its kinematic twin."""
    text = (REPO / "robots" / "shadow_ff.urdf").read_text()
    text = text.replace("rh_FFJ", "J").replace("rh_fftip", "fftip").replace("rh_palm", "palm")
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def toy_run(tmp_path_factory) -> Path:
    """A toy-finger physics run of train/babble.py (600 movements, one evaluation)."""
    out = tmp_path_factory.mktemp("physics") / "run"
    rc = babble.main(["--mjcf", str(TOY), "--movements", "600", "--eval-points", "1", "--out", str(out),
                      "--no-progress"])
    assert rc == 0 and (out / "checkpoint.pt").is_file()
    return out


@pytest.fixture(scope="module")
def kinematic_run(tmp_path_factory) -> Path:
    """A small kinematic (URDF) run of the toy finger's twin."""
    folder = tmp_path_factory.mktemp("kinematic")
    urdf = toy_urdf(folder / "toy_finger.urdf")
    trainer = Trainer(BabbleConfig(urdf=str(urdf), tips=("fftip",), movements=300, eval_points=1, probe_size=16,
                                   n_basis=16))
    trainer.run()
    save_checkpoint(folder / "checkpoint.pt", trainer, metrics=trainer.summary())
    return folder


@pytest.fixture(scope="module")
def report(toy_run, tmp_path_factory):
    """The script run once on the toy run, recording who read the simulator's Jacobian while which controller ran."""
    from cortex_ik.mujoco_plant import MujocoPlant

    out = tmp_path_factory.mktemp("physics_report")
    urdf = toy_urdf(out.parent / "toy_twin.urdf")
    calls: dict[str, int] = {}
    active = {"name": None}
    original_jacobian, original_evaluate = MujocoPlant.site_jacobian, physics.evaluate

    def counted_jacobian(self):
        calls[active["name"]] = calls.get(active["name"], 0) + 1
        return original_jacobian(self)

    def tracked_evaluate(ev, name, controller, reads, *rest):
        active["name"] = name
        try:
            return original_evaluate(ev, name, controller, reads, *rest)
        finally:
            active["name"] = None

    mp = pytest.MonkeyPatch()
    mp.setattr(MujocoPlant, "site_jacobian", counted_jacobian)
    mp.setattr(physics, "evaluate", tracked_evaluate)
    try:
        rc = physics.main(["--run", str(toy_run), "--out", str(out), "--urdf", str(urdf), "--no-progress"])
    finally:
        mp.undo()
    assert rc == 0
    return out, json.loads((out / "physics.json").read_text()), calls


def _numbers(obj):
    if isinstance(obj, dict):
        for v in obj.values():
            yield from _numbers(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _numbers(v)
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        yield obj


def test_writes_the_json_the_markdown_and_the_figure(report):
    out, res, _ = report
    assert (out / "fig_physics_reach.png").read_bytes()[:8] == PNG_MAGIC
    md = (out / "physics.md").read_text()
    assert "python eval/physics.py --run" in md and res["plant"]["sha256"][:12] in md
    assert "reads only sensing" in md and "fig_physics_reach.png" in md
    assert json.loads((out / "physics.json").read_text(), parse_constant=lambda c: pytest.fail(c))


def test_every_controller_and_finger_has_finite_numbers(report):
    _, res, _ = report
    assert res["controllers"] == list(physics.CONTROLLERS)
    assert res["notes"] == []  # the toy twin URDF describes the toy finger: nothing skipped
    pairs = {(r["tip"], r["controller"]) for r in res["rows"]}
    assert pairs == {(tip, c) for tip in res["plant"]["tips"] for c in physics.CONTROLLERS}
    for row in res["rows"]:
        for block in ("end", "after", "open_loop", "without_vision"):  # the run babbled a position model
            for key in ("mean_mm", "max_mm", "within_0.1_mm_pct", "within_0.05_mm_pct"):
                assert row[block][key] is not None and math.isfinite(row[block][key]), (row["controller"], key)
        for key in ("peak_speed_mps_mean", "single_peaked_pct", "time_to_peak_ratio_mean", "curvature_pct_mean"):
            assert row[key] is not None and math.isfinite(row[key]), (row["controller"], key)
        assert len(row["error_mm"]) == 18 and row["peak_speed_mps_mean"] > 0
        assert 0.0 < row["time_to_peak_ratio_mean"] < 1.0
    assert all(math.isfinite(v) for v in _numbers(res["rows"]))
    t = res["timing"]
    assert t["physics_steps"] > 0 and t["physics_steps_per_s"] > 0 and 0.0 < t["physics_share"] <= 1.0
    assert set(t["controllers"]) == set(physics.CONTROLLERS)


def test_the_learned_map_reaches_in_physics(report):
    _, res, _ = report
    direct = next(r for r in res["rows"] if r["controller"] == "direct")
    assert direct["after"]["mean_mm"] < 0.1 and direct["open_loop"]["mean_mm"] < 5.0
    assert direct["single_peaked_pct"] >= 90.0
    # without vision, on the position model babbled alongside: far better than planned once, and in the table
    assert direct["without_vision"]["mean_mm"] < 0.25 * direct["open_loop"]["mean_mm"]
    assert "no vision" in (report[0] / "physics.md").read_text()


def test_only_the_simulator_baseline_reads_the_simulators_jacobian(report):
    _, res, calls = report
    assert calls.get("direct", 0) == 0 and calls.get("forward", 0) == 0 and calls.get("corrected", 0) == 0
    assert calls.get("position", 0) == 0  # the position model and the joints' response are learned from sensing
    assert calls.get("urdf-pinv", 0) == 0 and calls.get("urdf-dls", 0) == 0
    assert calls.get("mujoco-pinv", 0) > 0
    assert set(calls) <= {"mujoco-pinv"}  # nothing outside an evaluation (the figure, the setup) read it either
    counted = {r["controller"]: r["simulator_jacobian_calls"] for r in res["rows"]}
    assert counted == {"direct": 0, "forward": 0, "corrected": 0, "position": 0, "urdf-pinv": 0, "urdf-dls": 0,
                       "mujoco-pinv": calls["mujoco-pinv"]}


def test_the_figure_compares_against_the_kinematic_twin(report):
    _, res, _ = report
    fig = res["figure"]
    assert fig["tip"] == "fftip" and "pseudoinverse" in fig["kinematic"]
    assert fig["kinematic_error_mm"] < 0.1 and fig["start_offset_mm"] < 0.5  # same kinematics, same start joints


def test_a_kinematic_runs_learned_map_drives_the_kinematic_column(kinematic_run):
    from cortex_ik.reach import ReachSettings

    finger, ctrl, label = physics.kinematic_finger(DATA / "unused.urdf", "fftip", "palm", kinematic_run)
    assert "learned map" in label and finger.joint_names == ["J4", "J3", "J2", "J1"]
    theta0 = torch.tensor([0.0, 0.174533, 1.047198, 0.523599], dtype=torch.float64)
    x0 = finger.fk(theta0)
    out = physics.kinematic_reach(finger, ctrl, ["J4", "J3", "J2", "J1"], theta0, x0,
                                  x0 + torch.tensor([0.0, 0.005, 0.0], dtype=torch.float64), ReachSettings(),
                                  until_s=4.0)
    assert out["error_mm"] < 0.5 and out["start_offset_mm"] < 1e-9
    assert out["t"][-1] == pytest.approx(4.0, abs=0.006) and out["theta"].shape == (len(out["t"]), 4)


def test_without_a_matching_urdf_the_urdf_baselines_are_skipped_with_a_note(toy_run):
    from cortex_ik.checkpoint import load_checkpoint, plant_and_net

    plant, net = plant_and_net(load_checkpoint(toy_run / "checkpoint.pt"), batch=2)
    ctrls, notes = physics.make_controllers(plant, net, physics.DEFAULT_URDF, physics.CONTROLLERS)
    assert list(ctrls) == ["direct", "mujoco-pinv"]
    assert len(notes) == 1 and "urdf-pinv and urdf-dls skipped" in notes[0] and "\n" not in notes[0]


def test_a_kinematic_checkpoint_is_refused_with_exit_2_and_one_line(kinematic_run, tmp_path):
    proc = subprocess.run([sys.executable, str(REPO / "eval" / "physics.py"), "--run", str(kinematic_run), "--out",
                           str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "MuJoCo" in lines[0] and "URDF" in lines[0], proc.stderr
    assert not (tmp_path / "out").exists()


def test_bad_controller_names_are_refused():
    with pytest.raises(ValueError, match="--controllers"):
        physics.parse_controllers("direct,bogus")
    with pytest.raises(ValueError, match="direct"):
        physics.parse_controllers("mujoco-pinv")
    assert physics.parse_controllers("mujoco-pinv,direct") == ["direct", "mujoco-pinv"]
