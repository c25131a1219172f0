"""eval/reach.py end to end: the O.csv contract on the 18 protocol targets, and every bad input it refuses.

The round trips run the script as a user would (a subprocess); the bad-input cases call its ``cli(argv)``
in-process (same code path, minus a second of interpreter start-up each) and check the exit status, the
one-line message and that no output file appears.
"""

from __future__ import annotations

import csv
import math
import os
import random
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from conftest import load_script
from cortex_ik import protocol
from cortex_ik.checkpoint import save_checkpoint
from cortex_ik.kinematics import DEFAULT_URDF, Finger
from cortex_ik.training import BabbleConfig, Trainer

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "eval" / "reach.py"
COLUMNS = ["x", "y", "z", "rh_FFJ4", "rh_FFJ3", "rh_FFJ2", "rh_FFJ1", "tip_x", "tip_y", "tip_z", "error_mm",
           "reached", "steps", "peak_joint_speed"]
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}  # a shared 2-core box: oversubscribed threads cost 10x or more


reach_script = load_script(SCRIPT, "reach_script")



@pytest.fixture(scope="module")
def targets18() -> torch.Tensor:
    finger = Finger(dtype=torch.float64)
    return protocol.targets(finger.fk(protocol.start_posture()))


@pytest.fixture(scope="module")
def targets_csv(tmp_path_factory, targets18) -> Path:
    """The 18 protocol targets with an extra label column (which must be ignored)."""
    path = tmp_path_factory.mktemp("targets") / "targets.csv"
    rows = ["label,x,y,z"] + [f"t{i + 1},{x!r},{y!r},{z!r}" for i, (x, y, z) in enumerate(targets18.tolist())]
    path.write_text("\n".join(rows) + "\n")
    return path


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    """A small trained model (600 movements, K = 16)."""
    trainer = Trainer(BabbleConfig(movements=600, eval_points=1, n_basis=16, seed=0))
    trainer.run()
    path = tmp_path_factory.mktemp("ckpt") / "checkpoint.pt"
    save_checkpoint(path, trainer)
    return path


def run_script(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True,
                          timeout=120, env=ENV)


def read_out(path: Path) -> tuple[list[str], list[dict]]:
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        return list(reader.fieldnames), list(reader)


def check_table(path: Path, targets: torch.Tensor, finger: Finger) -> list[dict]:
    """Columns exact, one row per target in order, numbers finite, error_mm = 1000·|tip − target|."""
    header, rows = read_out(path)
    assert header == COLUMNS
    assert len(rows) == targets.shape[0]
    for row, target in zip(rows, targets.tolist(), strict=True):
        xyz = [float(row[c]) for c in ("x", "y", "z")]
        assert xyz == target  # same order, written exactly
        tip = torch.tensor([float(row[c]) for c in ("tip_x", "tip_y", "tip_z")], dtype=torch.float64)
        err = float(row["error_mm"])
        distance_mm = 1000 * float((tip - torch.tensor(target, dtype=torch.float64)).norm())
        assert math.isfinite(err) and err == pytest.approx(distance_mm, rel=1e-9, abs=1e-12)
        q = torch.tensor([float(row[c]) for c in COLUMNS[3:7]], dtype=torch.float64)
        # The reported tip is the forward kinematics of the reported joints.
        torch.testing.assert_close(finger.fk(q), tip, rtol=0, atol=1e-7)
        assert row["reached"] in ("true", "false")
        assert (row["reached"] == "true") == (err <= 0.1)
        assert int(row["steps"]) > 0
        assert math.isfinite(float(row["peak_joint_speed"])) and float(row["peak_joint_speed"]) >= 0
    return rows


@pytest.mark.parametrize("controller", ["pinv", "direct"])
def test_round_trip_reaches_all_18_targets(controller, targets_csv, targets18, checkpoint, tmp_path):
    out = tmp_path / "out" / "reached.csv"  # the folder does not exist yet
    proc = run_script("--checkpoint", checkpoint, "--targets", targets_csv, "--out", out, "--controller", controller)
    assert proc.returncode == 0, proc.stderr
    rows = check_table(out, targets18, Finger(dtype=torch.float64))
    assert all(r["reached"] == "true" for r in rows)
    assert "18/18 targets reached" in proc.stdout
    assert [p.name for p in out.parent.iterdir()] == ["reached.csv"]  # no temporary file left behind


def test_start_option_in_degrees_matches_the_default_start(targets_csv, checkpoint, tmp_path):
    default, explicit = tmp_path / "a.csv", tmp_path / "b.csv"
    base = ["--checkpoint", str(checkpoint), "--targets", str(targets_csv), "--controller", "dls"]
    assert reach_script.cli([*base, "--out", str(default)]) == 0
    assert reach_script.cli([*base, "--out", str(explicit), "--start", "0,10,60,30"]) == 0
    assert default.read_text() == explicit.read_text()
    other = tmp_path / "c.csv"
    assert reach_script.cli([*base, "--out", str(other), "--start=5,20,40,10"]) == 0
    assert other.read_text() != default.read_text()


def test_baselines_need_no_checkpoint(targets_csv, targets18, tmp_path):
    out = tmp_path / "pinv.csv"
    assert reach_script.cli(["--targets", str(targets_csv), "--out", str(out), "--controller", "pinv"]) == 0
    assert all(r["reached"] == "true" for r in check_table(out, targets18, Finger(dtype=torch.float64)))


def test_unreachable_target_is_reached_false_with_finite_numbers(checkpoint, tmp_path):
    path = tmp_path / "far.csv"
    path.write_text("x,y,z\n0.033,0.0,0.30\n1.0,1.0,1.0\n0.033,-0.05,0.14\n")
    finger = Finger(dtype=torch.float64)
    for controller in ("direct", "pinv", "dls"):
        out = tmp_path / f"far_{controller}.csv"
        code = reach_script.cli(["--checkpoint", str(checkpoint), "--targets", str(path), "--out", str(out),
                                 "--controller", controller])
        assert code == 0
        rows = check_table(out, torch.tensor([[0.033, 0.0, 0.30], [1.0, 1.0, 1.0], [0.033, -0.05, 0.14]],
                                             dtype=torch.float64), finger)
        assert [r["reached"] for r in rows[:2]] == ["false", "false"]
        assert float(rows[1]["error_mm"]) > 1000  # a metre and more away


def test_submovements_reach_what_the_movement_stopped_short_of(tmp_path):
    finger = Finger(dtype=torch.float64)
    start = torch.tensor([0.2946, -0.1920, 1.1053, 0.2763], dtype=torch.float64)  # the loop stops short from here
    targets = protocol.posture_targets(finger, start)
    path = tmp_path / "t.csv"
    path.write_text("x,y,z\n" + "".join(f"{x!r},{y!r},{z!r}\n" for x, y, z in targets.tolist()))
    base = ["--targets", str(path), "--controller", "pinv", "--start", ",".join(f"{math.degrees(a)!r}" for a in start)]
    assert reach_script.cli([*base, "--out", str(tmp_path / "plain.csv"), "--submovements", "0"]) == 0
    assert reach_script.cli([*base, "--out", str(tmp_path / "fixed.csv"), "--submovements", "4"]) == 0
    assert reach_script.cli([*base, "--out", str(tmp_path / "default.csv")]) == 0  # the library's default: 4
    plain = check_table(tmp_path / "plain.csv", targets, finger)
    header, fixed = read_out(tmp_path / "fixed.csv")
    assert header == [*COLUMNS, "submovements"]
    default = check_table(tmp_path / "default.csv", targets, finger)  # without the column
    assert [[r[c] for c in COLUMNS] for r in default] == [[r[c] for c in COLUMNS] for r in fixed]
    missed = [r["reached"] == "false" for r in plain]
    assert any(missed) and all(r["reached"] == "true" for r in fixed)
    assert [int(r["submovements"]) > 0 for r in fixed] == missed
    for a, b in zip(plain, fixed, strict=True):
        if a["reached"] == "true":  # a finger that reached holds still
            assert [a[c] for c in COLUMNS] == [b[c] for c in COLUMNS]


def test_the_forward_model_reaches_every_protocol_target(targets_csv, targets18, tmp_path):
    """--controller forward on a run that babbled a forward model (the position model of a URDF run): its damped
    inverse reaches the paper's 18 targets, in the same O.csv."""
    trainer = Trainer(BabbleConfig(movements=2000, eval_points=1, n_basis=16, seed=0, forward_model=True))
    trainer.run()
    save_checkpoint(tmp_path / "c.pt", trainer)
    out = tmp_path / "o.csv"
    assert reach_script.cli(["--checkpoint", str(tmp_path / "c.pt"), "--targets", str(targets_csv), "--out", str(out),
                             "--controller", "forward"]) == 0
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == COLUMNS and len(rows) == 18
    assert all(r["reached"] == "true" and float(r["error_mm"]) < 0.1 for r in rows), [r["error_mm"] for r in rows]
    # without vision, the loop closed on that position model: the same table, the true fingertips' errors
    blind = tmp_path / "blind.csv"
    args = ["--checkpoint", str(tmp_path / "c.pt"), "--targets", str(targets_csv)]
    assert reach_script.cli([*args, "--out", str(blind), "--no-vision"]) == 0
    with blind.open() as fh:
        blind_rows = list(csv.DictReader(fh))
    assert list(blind_rows[0]) == COLUMNS and len(blind_rows) == 18
    finger = Finger(dtype=torch.float64)
    for r, target in zip(blind_rows, targets18, strict=True):
        q = torch.tensor([float(r[j]) for j in COLUMNS[3:7]], dtype=torch.float64)
        assert math.isclose(float(r["error_mm"]), float((finger.fk(q) - target).norm()) * 1000, abs_tol=1e-9)
    assert 0 < max(float(r["error_mm"]) for r in blind_rows) < 1.0
    assert exit_code([*args, "--out", str(blind), "--no-vision", "--delay", "50"]) == 2


def test_urdf_override_must_be_the_trained_file(checkpoint, targets_csv, tmp_path):
    out = tmp_path / "o.csv"
    same = tmp_path / "copy.urdf"
    same.write_bytes(DEFAULT_URDF.read_bytes())
    argv = ["--checkpoint", str(checkpoint), "--targets", str(targets_csv), "--out", str(out)]
    assert reach_script.cli([*argv, "--urdf", str(same)]) == 0
    changed = tmp_path / "changed.urdf"
    changed.write_text(DEFAULT_URDF.read_text().replace('xyz="0 0 0.045"', 'xyz="0 0 0.046"', 1))
    assert changed.read_text() != same.read_text()
    out.unlink()
    assert reach_script.cli([*argv, "--urdf", str(changed)]) == 2
    assert not out.exists()


class _RunsCode:
    """Unpickling this calls os.mkdir(marker): the checkpoint that tries to run code."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.mkdir, (self.marker,))


def _bad_inputs(tmp: Path, checkpoint: Path, targets_csv: Path) -> dict:
    """name → (argv without --out, expected message fragment); every file is made here."""
    good = ["--targets", str(targets_csv)]
    ck = ["--checkpoint", str(checkpoint)]

    def csv_file(name, text):
        p = tmp / name
        p.write_text(text)
        return ["--targets", str(p)]

    data = checkpoint.read_bytes()
    (tmp / "truncated.pt").write_bytes(data[: len(data) // 2])
    (tmp / "corrupt.pt").write_bytes(random.Random(0).randbytes(4096))
    (tmp / "empty.pt").write_bytes(b"")
    torch.save({"weights": torch.zeros(3)}, tmp / "foreign.pt")
    torch.save({"format": "cortex_ik.checkpoint/1", "config": {}, "x": _RunsCode(tmp / "pwned")}, tmp / "evil.pt")
    (tmp / "a_folder").mkdir()
    return {
        "missing checkpoint": (["--checkpoint", str(tmp / "nope.pt"), *good], "checkpoint: no such file"),
        "checkpoint is a folder": (["--checkpoint", str(tmp / "a_folder"), *good], "is a folder"),
        "truncated checkpoint": (["--checkpoint", str(tmp / "truncated.pt"), *good], "truncated or corrupt"),
        "not a checkpoint": (["--checkpoint", str(tmp / "corrupt.pt"), *good], "is not a checkpoint file"),
        "empty checkpoint": (["--checkpoint", str(tmp / "empty.pt"), *good], "truncated or corrupt"),
        "not a cortex_ik checkpoint": (["--checkpoint", str(tmp / "foreign.pt"), *good], "is not a cortex_ik"),
        "checkpoint that runs code": (["--checkpoint", str(tmp / "evil.pt"), *good], "could run code"),
        "missing urdf": ([*ck, *good, "--urdf", str(tmp / "nope.urdf")], "urdf: no such file"),
        "missing targets": ([*ck, "--targets", str(tmp / "nope.csv")], "--targets: no such file"),
        "empty csv": ([*ck, *csv_file("empty.csv", "")], "is empty"),
        "header only": ([*ck, *csv_file("header.csv", "x,y,z\n")], "no data rows"),
        "missing column": ([*ck, *csv_file("noz.csv", "x,y\n0.03,-0.05\n")], "lacks column(s) z"),
        "non-numeric cell": ([*ck, *csv_file("text.csv", "x,y,z\n0.033,abc,0.14\n")], "row 2, column 'y'"),
        "NaN cell": ([*ck, *csv_file("nan.csv", "x,y,z\n0.033,-0.05,0.14\n0.03,nan,0.1\n")], "row 3"),
        "inf cell": ([*ck, *csv_file("inf.csv", "x,y,z\ninf,-0.05,0.14\n")], "expected a finite number"),
        "short row": ([*ck, *csv_file("short.csv", "x,y,z\n0.033,-0.05\n")], "no 'z' value"),
        "binary targets": ([*ck, "--targets", str(tmp / "corrupt.pt")], "--targets"),
        "start: 3 angles": ([*ck, *good, "--start", "0,10,60"], "expected 4 comma-separated"),
        "start: text": ([*ck, *good, "--start", "0,ten,60,30"], "--start: expected numbers"),
        "start: NaN": ([*ck, *good, "--start", "0,nan,60,30"], "--start: expected finite"),
        "start: outside limits": ([*ck, *good, "--start", "0,10,60,95"], "outside its limits"),
        "direct without checkpoint": ([*good], "--checkpoint: required"),
        "forward without checkpoint": ([*good, "--controller", "forward"], "--checkpoint: required for --controller "
                                                                             "forward"),
        "forward without a forward model": ([*ck, *good, "--controller", "forward"],
                                            "--controller forward: this checkpoint has no forward model"),
        "mujoco on a urdf run": ([*ck, *good, "--controller", "mujoco"], "--controller mujoco: needs a checkpoint "
                                                                          "trained on a command plant"),
        "bad controller": ([*ck, *good, "--controller", "jacobian"], "invalid choice"),
        "unknown option": ([*ck, *good, "--speed", "3"], "unrecognized arguments"),
        "submovements: negative": ([*ck, *good, "--submovements", "-1"], "--submovements: expected an integer >= 0"),
        "submovements: perturbed": ([*ck, *good, "--submovements", "1", "--delay", "50"],
                                    "--submovements: expected 0 with a perturbation"),
        "no vision without a position model": ([*ck, *good, "--no-vision"],
                                               "--no-vision: needs a checkpoint whose run babbled a position model"),
        "no vision without a checkpoint": ([*good, "--controller", "pinv", "--no-vision"],
                                           "--no-vision: needs a checkpoint"),
    }


BAD_NAMES = [
    "missing checkpoint", "checkpoint is a folder", "truncated checkpoint", "not a checkpoint", "empty checkpoint",
    "not a cortex_ik checkpoint", "checkpoint that runs code", "missing urdf", "missing targets", "empty csv",
    "header only", "missing column", "non-numeric cell", "NaN cell", "inf cell", "short row", "binary targets",
    "start: 3 angles", "start: text", "start: NaN", "start: outside limits", "direct without checkpoint",
    "forward without checkpoint", "forward without a forward model", "mujoco on a urdf run",
    "bad controller", "unknown option", "submovements: negative", "submovements: perturbed",
    "no vision without a position model", "no vision without a checkpoint",
]


@pytest.fixture(scope="module")
def bad_inputs(tmp_path_factory, checkpoint, targets_csv) -> tuple[Path, dict]:
    tmp = tmp_path_factory.mktemp("bad")
    return tmp, _bad_inputs(tmp, checkpoint, targets_csv)


def exit_code(argv: list[str]) -> int:
    """``cli(argv)``'s exit status, whether it returns it or argparse exits with it."""
    try:
        return reach_script.cli(argv)
    except SystemExit as exc:
        return exc.code


def test_every_bad_input_case_is_listed(bad_inputs):
    assert sorted(bad_inputs[1]) == sorted(BAD_NAMES)


@pytest.mark.parametrize("case", BAD_NAMES)
def test_bad_input_is_a_one_line_error_and_no_output(case, bad_inputs, tmp_path, capsys):
    folder, cases = bad_inputs
    argv, fragment = cases[case]
    out = tmp_path / "o.csv"
    assert exit_code([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("reach.py: error:") and fragment in lines[0], lines[0]
    assert not out.exists() and list(tmp_path.iterdir()) == []
    assert not (folder / "pwned").exists()  # the malicious checkpoint's code never ran


def test_failed_run_keeps_the_previous_output(checkpoint, targets_csv, tmp_path):
    out = tmp_path / "o.csv"
    assert reach_script.cli(["--checkpoint", str(checkpoint), "--targets", str(targets_csv), "--out", str(out)]) == 0
    before = out.read_bytes()
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y,z\n0.03,oops,0.1\n")
    assert reach_script.cli(["--checkpoint", str(checkpoint), "--targets", str(bad), "--out", str(out)]) == 2
    assert out.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv", "o.csv"]


def test_bad_input_from_the_command_line_has_no_traceback(targets_csv, tmp_path):
    proc = run_script("--checkpoint", tmp_path / "missing.pt", "--targets", targets_csv, "--out", tmp_path / "o.csv")
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [f"reach.py: error: checkpoint: no such file "
                                                f"{str(tmp_path / 'missing.pt')!r}"]
