"""Smoke tests of the evaluation scripts (eval/*.py) on a small trained model, and checks of their measures."""

from __future__ import annotations

import inspect
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import load_script
from cortex_ik import protocol
from cortex_ik.checkpoint import save_checkpoint
from cortex_ik.kinematics import Finger
from cortex_ik.training import BabbleConfig, Trainer

REPO = Path(__file__).resolve().parent.parent
EVAL = REPO / "eval"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def load_eval(name: str):
    return load_script(EVAL / f"{name}.py", f"_test_eval_{name}")


@pytest.fixture(scope="session")
def run_dir(tmp_path_factory) -> Path:
    """A run folder holding a small babbled model's checkpoint.pt (600 movements, 3 evaluations)."""
    trainer = Trainer(BabbleConfig(movements=600, eval_points=3, probe_size=16, n_basis=16))
    summary = trainer.run()
    out = tmp_path_factory.mktemp("run")
    save_checkpoint(out / "checkpoint.pt", trainer, metrics=summary)
    return out


@pytest.fixture(scope="session")
def finger() -> Finger:
    return Finger(dtype=torch.float64)


def assert_png(path: Path) -> None:
    assert path.is_file(), f"{path} was not written"
    data = path.read_bytes()
    assert len(data) > 10_000 and data.startswith(PNG_MAGIC), f"{path} is not a non-empty PNG"


# ------------------------------------------------------------------------------------------------ smoke tests


@pytest.mark.parametrize(
    "script, figures, numbers",
    [
        ("center_out", ["fig2a_center_out.png", "fig2b_learning.png"], "center_out.json"),
        ("kinematics", ["fig3_kinematics.png"], "kinematics.json"),
        ("singularity", ["fig4a_singularity.png"], "singularity.json"),
        ("triangle", ["fig4b_triangle.png"], "triangle.json"),
    ],
)
def test_script_writes_its_figures_and_numbers(run_dir, tmp_path, script, figures, numbers, capsys):
    out = tmp_path / "out"
    assert load_eval(script).main(["--run", str(run_dir), "--out", str(out)]) == 0
    for name in figures:
        assert_png(out / name)
    data = json.loads((out / numbers).read_text())
    assert data, f"{numbers} is empty"
    assert capsys.readouterr().out.strip(), "the script printed no summary"
    assert not list(out.glob(".*")), "a temporary file was left behind"


def test_report_writes_one_folder_with_every_figure_and_table(run_dir, tmp_path):
    out = tmp_path / "report"
    assert load_eval("report").main(["--checkpoint", str(run_dir / "checkpoint.pt"), "--out", str(out)]) == 0
    for name in ("fig2a_center_out.png", "fig2b_learning.png", "fig3_kinematics.png", "fig4a_singularity.png",
                 "fig4b_triangle.png"):
        assert_png(out / name)
        assert f"]({name})" in (out / "results.md").read_text(), f"results.md does not show {name}"
    md = (out / "results.md").read_text()
    for needle in ("4.17 ± 2.34", "0.40 ± 0.47", "0.40 ± 0.39", "| claim | paper | ours | how measured |",
                   "peak joint speed (rad/s)", "error at vertex (mm)", "damped least squares"):
        assert needle in md, f"results.md lacks {needle!r}"
    assert "nan" not in md.lower().replace("nanogpt", "")
    summary = json.loads((out / "report.json").read_text())
    assert set(summary["singularity_goal"]) >= {"met", "calm", "complete", "peak_ratio_vs_pinv"}
    assert "## Perturbations" in md and "](perturbations.png)" in md and "| delay 100 ms |" in md
    assert_png(out / "perturbations.png")


def test_report_hand_section(tmp_path):
    from conftest import DATA

    run = tmp_path / "hand"
    babble = load_script(EVAL.parent / "train" / "babble.py", "_test_babble_for_report")
    assert babble.cli(["--urdf", str(DATA / "toy_hand.urdf"), "--tip", "a_tip,b_tip", "--movements", "300",
                       "--eval-points", "2", "--n-basis", "8", "--out", str(run), "--no-progress"]) == 0
    lines = load_eval("report").hand_section(run, tmp_path)
    text = "\n".join(lines)
    assert "| a_tip | 2 |" in text and "| b_tip | 3 |" in text and "](fig_hand.png)" in text
    assert_png(tmp_path / "fig_hand.png")
    with pytest.raises(ValueError, match="--hand-run"):
        load_eval("report").hand_section(tmp_path / "none", tmp_path)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--checkpoint", "no/such/checkpoint.pt"], "checkpoint: no such file"),
        (["--run", "no/such/run"], "run: no such folder"),
    ],
)
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, args, message):
    proc = subprocess.run([sys.executable, str(EVAL / "center_out.py"), *args, "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"center_out.py: error: {message}"), proc.stderr
    assert not (tmp_path / "o").exists(), "output written despite the error"


def test_corrupt_checkpoint_is_a_value_error(tmp_path):
    bad = tmp_path / "checkpoint.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="checkpoint"):
        load_eval("singularity").main(["--checkpoint", str(bad), "--out", str(tmp_path / "o")])


def test_kinematics_rejects_a_target_out_of_range(run_dir, tmp_path):
    with pytest.raises(ValueError, match="target: expected an integer 1..18"):
        load_eval("kinematics").main(["--run", str(run_dir), "--out", str(tmp_path), "--target", "19"])


# ------------------------------------------------------------------------------------- measures with known answers


def test_kinematic_claims_of_a_straight_minimum_jerk_reach():
    t = np.linspace(0.0, 1.0, 201)
    tau = t / 1.0
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    start, delta = np.array([0.03, -0.05, 0.14]), np.array([0.0, 0.01, 0.005])
    xs = (start + np.outer(s, delta))[:, None, :].repeat(2, axis=1)  # (T, 2, 3)
    c = load_eval("kinematics").claims(t, xs)
    assert c["n_movements"] == 2 and c["n_single_peaked"] == 2
    assert c["r2_min"] > 0.99
    assert c["time_to_peak_ratio_mean"] == pytest.approx(0.5, abs=0.01)
    assert c["max_deviation_pct_max"] == pytest.approx(0.0, abs=1e-9)


def test_kinematic_claims_see_a_curved_path_and_a_constant_speed_ramp():
    t = np.linspace(0.0, 1.0, 401)
    ang = np.pi / 3 * t  # a 60° arc of radius 10 mm at constant speed
    x = np.stack([np.zeros_like(t), 0.01 * np.sin(ang), 0.01 * (1 - np.cos(ang))], axis=1)[:, None, :]
    c = load_eval("kinematics").claims(t, x)
    sagitta_pct = 100 * (1 - np.cos(np.pi / 6)) / (2 * np.sin(np.pi / 6))  # sagitta over chord of the arc
    assert c["max_deviation_pct_max"] == pytest.approx(sagitta_pct, rel=1e-3)
    s = 10 * t**3 - 15 * t**4 + 6 * t**5
    min_jerk = load_eval("kinematics").claims(t, x[-1] * s[:, None, None])
    assert c["r2_min"] < min_jerk["r2_min"] - 0.005  # a constant-speed ramp is a worse sigmoid than min-jerk


def test_best_reachable_point_of_targets_beyond_the_outstretched_finger(finger):
    sing = load_eval("singularity")
    targets = protocol.singular_targets()
    x_best, _ = sing.best_reachable(finger, targets)
    outstretched = finger.fk(torch.zeros(4, dtype=torch.float64))
    torch.testing.assert_close(x_best, outstretched.expand(3, 3), atol=1e-6, rtol=0)
    reachable = protocol.targets(finger.fk(protocol.start_posture()))[:3]
    torch.testing.assert_close(sing.best_reachable(finger, reachable)[0], reachable, atol=1e-7, rtol=0)


def test_singularity_measures_separate_pinv_from_dls(run_dir):
    sing = load_eval("singularity")
    _, finger, net = load_eval("report").load_run(run_dir / "checkpoint.pt")
    data = sing.evaluate(finger, net)
    p, d = data["measures"]["pinv"], data["measures"]["dls"]
    for k in (1, 2):  # beyond reach
        assert p["peak_joint_speed"][k] > 3 * d["peak_joint_speed"][k]  # pinv bursts near the singularity
        assert d["dist_to_best_mm"][k] < sing.COMPLETE_GOAL_MM  # DLS stretches out fully
        assert d["error_mm"][k] == pytest.approx(k, abs=0.01)  # 1 and 2 mm beyond: the best possible error
    assert d["rms_joint_accel"][1] < p["rms_joint_accel"][1]
    goal = data["goal"]
    assert goal["dls_calm"] and goal["dls_complete"]
    assert goal["met"] == (goal["calm"] and goal["complete"])


def test_triangle_vertices_and_side_deviation(finger):
    tri = load_eval("triangle")
    q0 = protocol.start_posture()
    v = tri.triangle_vertices(finger, q0)
    sides = [float((v[(k + 1) % 3] - v[k]).norm()) * 1e3 for k in range(3)]
    assert min(sides) >= tri.MIN_SIDE_MM
    assert float(v[2, 0]) == pytest.approx(0.043, abs=1e-9)  # V2 in the front plane
    torch.testing.assert_close(v[0], finger.fk(q0))
    # a path bowing 1 mm off a 20 mm side deviates 5 %
    a, b = torch.tensor([0.0, 0.0, 0.0]), torch.tensor([0.02, 0.0, 0.0])
    s = torch.linspace(0, 1, 101)
    path = torch.stack([0.02 * s, 0.001 * 4 * s * (1 - s), torch.zeros_like(s)], dim=1)
    dev = tri.side_deviation(path, a, b)
    assert dev["max_deviation_mm"] == pytest.approx(1.0, rel=1e-6)
    assert dev["max_deviation_pct"] == pytest.approx(5.0, rel=1e-6)
    with pytest.raises(ValueError, match="side_mm"):
        tri.triangle_vertices(finger, q0, side_mm=10.0)


def test_layer_check_measures_the_defaults_on_a_checkpoint(run_dir, tmp_path, capsys):
    check = load_eval("layer_check")
    out = tmp_path / "layer.json"
    assert check.main(["--checkpoint", str(run_dir / "checkpoint.pt"), "--frames", "32", "--json", str(out)]) == 0
    rows = json.loads(out.read_text())
    from cortex_ik import DirectIK

    defaults = inspect.signature(DirectIK).parameters
    assert rows[0]["solve_steps"] == defaults["solve_steps"].default  # the layer's defaults
    assert rows[0]["polish_steps"] == defaults["polish_steps"].default
    for kind in ("near", "anywhere", "stream"):
        r = rows[0][kind]
        assert 0.0 <= r["within_0_01_mm"] <= r["within_0_1_mm"] <= 1.0 and r["frames_per_s"] > 0
    assert rows[0]["near"]["within_0_01_mm"] > 0.9  # the hybrid lands even a small model's near targets
    assert "stream" in capsys.readouterr().out
    assert check.run_cli(check.main, "layer_check.py", ["--checkpoint", str(tmp_path / "none.pt")]) == 2


def test_the_paper_scripts_start_where_the_checkpoint_started(tmp_path):
    import math

    trainer = Trainer(BabbleConfig(movements=300, eval_points=1, probe_size=16, n_basis=16,
                                   start={"rh_FFJ3": 25.0, "rh_FFJ2": 40.0}))
    trainer.run()
    save_checkpoint(tmp_path / "checkpoint.pt", trainer)
    common = load_eval("_common")
    ckpt, finger, _ = common.load_run(tmp_path / "checkpoint.pt")
    start = common.start_of(ckpt, finger)
    assert math.degrees(float(start[1])) == pytest.approx(25.0) and math.degrees(float(start[2])) == pytest.approx(40.0)
    assert common.mcp_column(finger) == finger.joint_names.index("rh_FFJ3")
    data = load_eval("center_out").evaluate(ckpt, finger, trainer.net.finger(0), q0=start)
    torch.testing.assert_close(data["result"].x[0, 0], finger.fk(start))  # the reaches leave from that posture
    tri = load_eval("triangle")
    torch.testing.assert_close(tri.triangle_vertices(finger, start)[0], finger.fk(start))


def test_starts_reaches_from_every_start_with_each_controller(run_dir, tmp_path, capsys):
    starts = load_eval("starts")
    out = tmp_path / "starts.json"
    assert starts.main(["--checkpoint", str(run_dir / "checkpoint.pt"), "--random", "1", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    rows = {(r["start"], r["controller"]): r for r in result["rows"]}
    assert set(rows) == {(s, c) for s in ("start", "mid-range", "random 0") for c in ("G", "pinv")}
    assert all(m["blind_mm"] is None for m in result["maps"])  # no position model to see through
    tip = result["tips"][0]
    assert rows[("start", "pinv")]["within_0_01_mm"][tip] == 18  # the exact Jacobian from the paper's start
    assert rows[("mid-range", "pinv")]["within_0_01_mm"][tip] == 18  # targets away from q0 are reachable
    assert result["limit_method"] == "project"
    maps = {m["controller"]: m for m in result["maps"]}
    assert maps["pinv"]["inverse_error"][tip] < 1e-9 < maps["G"]["inverse_error"][tip]  # J J⁺ = I exactly
    assert maps["pinv"]["open_loop_mm"][tip] < maps["G"]["open_loop_mm"][tip]
    for r in rows.values():
        assert 0 <= r["within_0_01_mm"][tip] <= 18 and r["max_mm"][tip] >= 0
    assert "of 18 within 0.01 mm" in capsys.readouterr().out
    assert starts.run_cli(starts.main, "starts.py", ["--checkpoint", str(run_dir / "checkpoint.pt"),
                                                     "--random", "-1"]) == 2
    assert starts.main(["--checkpoint", str(run_dir / "checkpoint.pt"), "--random", "0", "--limit-method", "replan",
                        "--json", str(out)]) == 0
    assert json.loads(out.read_text())["limit_method"] == "replan"
    assert starts.run_cli(starts.main, "starts.py", ["--checkpoint", str(tmp_path / "none.pt")]) == 2
    assert starts.run_cli(starts.main, "starts.py", ["--checkpoint", str(run_dir / "checkpoint.pt"),
                                                     "--submovements", "-1"]) == 2
    assert "--submovements: expected an integer >= 0" in capsys.readouterr().err


def test_starts_reaches_hidden_targets_over_the_whole_joint_box(run_dir, tmp_path, capsys):
    """--hidden N: from each start every controller reaches N targets drawn over the finger's whole joint box (seeded,
    apart from the starts' draw), and the share within the tolerance is reported; a negative N is refused."""
    starts = load_eval("starts")
    from cortex_ik.checkpoint import hand_and_net

    hand, _, _ = hand_and_net(torch.load(run_dir / "checkpoint.pt", weights_only=False))
    goals = starts.hidden_targets(hand, 6, 0)
    assert goals.shape == (6, 1, 3)
    assert torch.equal(goals, starts.hidden_targets(hand, 6, 0))
    assert not torch.equal(goals, starts.hidden_targets(hand, 6, 1))
    out = tmp_path / "hidden.json"
    assert starts.main(["--checkpoint", str(run_dir / "checkpoint.pt"), "--random", "0", "--hidden", "6",
                        "--controllers", "pinv", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    tip = result["tips"][0]
    assert result["hidden"] == 6
    assert [(r["start"], r["controller"]) for r in result["hidden_rows"]] == [("start", "pinv"), ("mid-range", "pinv")]
    for r in result["hidden_rows"]:
        share = r["share_within"][tip]
        assert round(share * 6) == share * 6 and share >= 0.5  # counts of 6; the exact Jacobian reaches most
        assert r["max_mm"][tip] >= 0
    assert "% of 6 hidden targets within 0.01 mm" in capsys.readouterr().out
    assert starts.run_cli(starts.main, "starts.py", ["--checkpoint", str(run_dir / "checkpoint.pt"),
                                                     "--hidden", "-1"]) == 2
    assert "--hidden: expected an integer >= 0" in capsys.readouterr().err


def test_starts_plans_around_limits_as_the_checkpoints_own_evaluations_did(tmp_path, capsys):
    """Without --limit-method, starts.py plans as the run's training evaluations did: a hand run's replan (a finger
    run's project is checked above); --limit-method overrides it."""
    starts = load_eval("starts")
    trainer = Trainer(BabbleConfig(urdf=str(REPO / "robots" / "shadow_hand.urdf"), movements=100, eval_points=1,
                                   probe_size=16, n_basis=8))
    trainer.run()
    save_checkpoint(tmp_path / "checkpoint.pt", trainer)
    out = tmp_path / "starts.json"
    args = ["--checkpoint", str(tmp_path / "checkpoint.pt"), "--random", "0", "--controllers", "pinv"]
    assert starts.main([*args, "--json", str(out)]) == 0
    assert json.loads(out.read_text())["limit_method"] == trainer.config.limit_method == "replan"
    assert "limit method: replan (the checkpoint's own)" in capsys.readouterr().out
    assert starts.main([*args, "--limit-method", "project", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["limit_method"] == "project"
    # The run's forward model is a position model: each map also has its closed loop without vision
    capsys.readouterr()
    assert starts.main([*args[:-1], "forward,pinv", "--json", str(out)]) == 0
    maps = json.loads(out.read_text())["maps"]
    assert [m["controller"] for m in maps] == ["forward", "pinv"]
    for m in maps:
        assert set(m["blind_mm"]) == set(trainer.hand.tips)
        assert all(math.isfinite(v) and v >= 0 for v in m["blind_mm"].values())
    assert "/ without vision, mm" in capsys.readouterr().out


def test_starts_runs_only_the_controllers_asked_for(run_dir, tmp_path, capsys):
    starts = load_eval("starts")
    out = tmp_path / "starts.json"
    path = str(run_dir / "checkpoint.pt")
    assert starts.main(["--checkpoint", path, "--random", "0", "--controllers", "pinv", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert {r["controller"] for r in result["rows"]} == {"pinv"}
    assert [m["controller"] for m in result["maps"]] == ["pinv"]
    full = {(r["start"], r["controller"]): r for r in starts.measure(run_dir / "checkpoint.pt", 0, 0)["rows"]}
    for r in result["rows"]:  # the same reach as among all of them
        assert r == full[(r["start"], "pinv")]
    capsys.readouterr()
    assert starts.run_cli(starts.main, "starts.py", ["--checkpoint", path, "--controllers", "forward"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--controllers: forward need(s) a forward model" in err[0]
    assert starts.run_cli(starts.main, "starts.py", ["--checkpoint", path, "--controllers", "G,exact"]) == 2
    expected = "--controllers: expected names from G, G+A, forward, corrected, pinv, got 'G,exact'"
    assert expected in capsys.readouterr().err
    assert starts.run_cli(starts.main, "starts.py", ["--checkpoint", path, "--controllers", "corrected"]) == 2
    assert "--controllers: corrected need(s) a forward model" in capsys.readouterr().err


def test_starts_with_submovements_never_ends_farther_and_counts_them(run_dir, tmp_path, capsys):
    starts = load_eval("starts")
    path = run_dir / "checkpoint.pt"
    from cortex_ik.reach import DEFAULT_SUBMOVEMENTS

    plain = starts.measure(path, 1, 0, submovements=0)
    fixed = starts.measure(path, 1, 0)  # the library's default
    assert fixed["submovements"] == DEFAULT_SUBMOVEMENTS and plain["submovements"] == 0
    for a, b in zip(plain["rows"], fixed["rows"], strict=True):
        tip = plain["tips"][0]
        assert (a["start"], a["controller"]) == (b["start"], b["controller"]) and a["submovements"] == 0
        if a["within_0_01_mm"][tip] == 18:  # nothing to correct: the same reach, bit for bit
            assert b["submovements"] == 0 and b["max_mm"] == a["max_mm"]
        else:
            assert b["submovements"] > 0
    assert fixed["maps"] == plain["maps"]


def test_capacity_measures_what_more_units_can_represent(tmp_path, capsys):
    """eval/capacity.py: G fitted to exact linear displacements; more units represent the inverse better, and the
    features per finger are the normal equations' size, 3·K·(1 + n)."""
    capacity = load_eval("capacity")
    out = tmp_path / "capacity.json"
    args = ["--urdf", str(REPO / "robots" / "shadow_ff.urdf"), "--samples", "3000"]
    assert capacity.main([*args, "--basis", "2,16", "--json", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert [r["n_basis"] for r in rows] == [2, 16]
    assert [r["features_per_finger"] for r in rows] == [3 * 2 * 5, 3 * 16 * 5]
    (small,), (large,) = (r["inverse_error"].values() for r in rows)
    assert 0 < large < small < 1.8
    assert "best-case ‖JG − I‖" in capsys.readouterr().out
    for bad, message in (("a,b", "--basis: expected comma-separated integers >= 1"), ("0", "--basis: expected")):
        assert capacity.run_cli(capacity.main, "capacity.py", [*args, "--basis", bad]) == 2
        assert message in capsys.readouterr().err
    assert capacity.run_cli(capacity.main, "capacity.py", [*args[:2], "--samples", "0"]) == 2
    assert "--samples: expected an integer >= 1" in capsys.readouterr().err


def test_starts_without_vision_counts_the_true_fingertips_at_its_tolerance(tmp_path, capsys):
    """--no-vision closes every reach on the run's position model; --tol-mm sets the count's tolerance. Without a
    position model, and with a bad tolerance, one line each."""
    starts = load_eval("starts")
    trainer = Trainer(BabbleConfig(urdf=str(REPO / "robots" / "shadow_hand.urdf"), movements=1000, eval_points=1,
                                   probe_size=16, n_basis=8))
    trainer.run()
    save_checkpoint(tmp_path / "checkpoint.pt", trainer)
    args = ["--checkpoint", str(tmp_path / "checkpoint.pt"), "--random", "0", "--controllers", "forward"]
    out = tmp_path / "starts.json"
    assert starts.main([*args, "--json", str(out)]) == 0
    seeing = json.loads(out.read_text())
    assert starts.main([*args, "--no-vision", "--tol-mm", "0.5", "--json", str(out), "--figure",
                        str(tmp_path / "vision.png")]) == 0
    assert_png(tmp_path / "vision.png")
    blind = json.loads(out.read_text())
    assert blind["no_vision"] and blind["tol_mm"] == 0.5 and not seeing["no_vision"]
    printed = capsys.readouterr().out
    assert "without vision, on the run's position model" in printed and "(of 18 within 0.5 mm)" in printed
    assert starts.run_cli(starts.main, "starts.py", [*args, "--figure", str(tmp_path / "v.pdf")]) == 2
    assert "--figure: expected a .png file name" in capsys.readouterr().err
    for a, b in zip(seeing["rows"], blind["rows"], strict=True):
        assert set(b) >= {"within_0_5_mm"} and "within_0_01_mm" in a
        # the loop with vision ends where it sees the target; without it, the model's error remains
        assert max(b["max_mm"].values()) > max(a["max_mm"].values())
    assert starts.run_cli(starts.main, "starts.py", [*args, "--tol-mm", "0"]) == 2
    assert "--tol-mm: expected a finite number > 0" in capsys.readouterr().err
    finger = Trainer(BabbleConfig(movements=200, eval_points=1, probe_size=16, n_basis=8))
    finger.run()
    save_checkpoint(tmp_path / "finger.pt", finger)
    assert starts.run_cli(starts.main, "starts.py", ["--checkpoint", str(tmp_path / "finger.pt"), "--random", "0",
                                                     "--no-vision"]) == 2
    assert "has no position model to close the loop on" in capsys.readouterr().err  # a finger run babbles none


def test_position_error_measures_each_basis_over_the_joint_box(tmp_path, capsys):
    """eval/position_error.py: the Fourier model of a revolute hand is within a micrometre everywhere, the Gaussian
    one of the same babbling millimetres off at the edges; a finger run without a position model is one line."""
    script = load_eval("position_error")
    paths = []
    for basis in ("fourier", "gaussian"):
        trainer = Trainer(BabbleConfig(urdf=str(REPO / "robots" / "shadow_hand.urdf"), tips=("rh_fftip", "rh_thtip"),
                                       movements=1000, eval_points=1, probe_size=16, n_basis=8,
                                       position_basis=basis))
        trainer.run()
        paths.append(tmp_path / f"{basis}.pt")
        save_checkpoint(paths[-1], trainer)
    out = tmp_path / "p.json"
    assert script.main(["--checkpoint", str(paths[0]), "--checkpoint", str(paths[1]), "--samples", "2000",
                        "--json", str(out)]) == 0
    fourier, gaussian = json.loads(out.read_text())
    assert (fourier["basis"], gaussian["basis"]) == ("fourier", "gaussian")
    assert fourier["features_per_finger"] == 3 ** 5 and gaussian["features_per_finger"] == 8 * 6  # the widest's
    assert [fourier["fingers"][t]["features"] for t in ("rh_fftip", "rh_thtip")] == [3 ** 4, 3 ** 5]  # FF: 4 joints
    assert [gaussian["fingers"][t]["features"] for t in ("rh_fftip", "rh_thtip")] == [8 * 5, 8 * 6]
    for tip in ("rh_fftip", "rh_thtip"):
        f, g = fourier["fingers"][tip], gaussian["fingers"][tip]
        assert f["max_mm"] < 0.01 and f["mean_mm"] <= f["p95_mm"] <= f["max_mm"]
        assert g["edge_mean_mm"] > g["mean_mm"] > 100 * f["mean_mm"] and g["edge_samples"] > 0
    assert "over the joint box" in capsys.readouterr().out
    finger = Trainer(BabbleConfig(movements=200, eval_points=1, probe_size=16, n_basis=8))
    finger.run()
    save_checkpoint(tmp_path / "finger.pt", finger)
    assert script.run_cli(script.main, "position_error.py", ["--checkpoint", str(tmp_path / "finger.pt")]) == 2
    assert "has no position model" in capsys.readouterr().err
    assert script.run_cli(script.main, "position_error.py", ["--checkpoint", str(paths[0]), "--samples", "0"]) == 2
    assert "--samples: expected an integer >= 1" in capsys.readouterr().err
