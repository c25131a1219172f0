"""Reliability: crash-safe checkpoints, exact resume, determinism, the divergence guard, and loud bad input.

The configs are tiny (600–1200 movements, K = 16) so the file runs in well under a minute; bit-exactness is
checked on the CPU with one thread, where it is a guarantee rather than a coincidence.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from conftest import load_script
from cortex_ik import babbling, checkpoint
from cortex_ik.checkpoint import atomic_write_bytes, finger_and_net, load_checkpoint, save_checkpoint
from cortex_ik.kinematics import DEFAULT_URDF, Finger
from cortex_ik.reach import PinvController, reach
from cortex_ik.training import BabbleConfig, DivergenceError, Trainer

ROOT = Path(__file__).resolve().parent.parent
BABBLE = ROOT / "train" / "babble.py"
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}
TINY = ["--movements", "600", "--eval-points", "3", "--n-basis", "16", "--no-progress"]


babble = load_script(BABBLE, "babble_script")



def run_babble(argv) -> int:
    try:
        return babble.cli([str(a) for a in argv])
    except SystemExit as exc:  # argparse's own usage errors
        return exc.code


def deterministic_part(run: Path) -> dict:
    """metrics.json without ``timing`` (wall-clock and checkpoint times, where the run resumed)."""
    metrics = json.loads((run / "metrics.json").read_text())
    assert set(metrics["timing"]) >= {"wall_time_s", "checkpoint_s", "checkpoints", "resumed_from_movements"}
    metrics.pop("timing")
    return metrics


def tiny_config(**kw) -> BabbleConfig:
    return BabbleConfig(**{"movements": 600, "eval_points": 3, "n_basis": 16, "probe_size": 32, **kw})


# ------------------------------------------------------------------------------------------------------
# resume and determinism
# ------------------------------------------------------------------------------------------------------


class _Crash(Exception):
    pass


@pytest.mark.parametrize("eval_batch", [1, 3])
@pytest.mark.parametrize("learner", ["lstsq", "adam", "lstsq-adam"])
def test_trainer_resumed_from_a_checkpoint_continues_bit_for_bit(learner, eval_batch, tmp_path):
    # eval_batch 3: the first block is the start and two evaluation points, so the crash comes at its end
    cfg = dict(learner=learner, movements=800, eval_points=4, batch=50, seed=4, eval_batch=eval_batch)
    if learner == "lstsq-adam":
        cfg["switch_after"] = 300  # switches before the crash at 400: the Adam state must survive too
    reference = Trainer(tiny_config(**cfg))
    expected = reference.run()
    path = tmp_path / "ck.pt"

    def crash_after_second(tr):
        save_checkpoint(path, tr)
        if len(tr.history) == 3:  # the start and two evaluation points
            raise _Crash

    with pytest.raises(_Crash):
        Trainer(tiny_config(**cfg)).run(on_checkpoint=crash_after_second)
    resumed = Trainer.from_checkpoint(load_checkpoint(path, resume_state=True))
    assert resumed.movements == 400 and len(resumed.history) == 3
    assert resumed.run() == expected
    for a, b in zip(resumed.history, reference.history, strict=True):
        torch.testing.assert_close(a["reach_error_mm"], b["reach_error_mm"], rtol=0, atol=0)
        assert a["loss"] == b["loss"] or (a["loss"] != a["loss"] and b["loss"] != b["loss"])
    for (name, p), q in zip(resumed.net.named_parameters(), reference.net.parameters(), strict=True):
        assert torch.equal(p, q), name


def test_same_seed_gives_identical_metrics_and_another_seed_does_not(tmp_path):
    for name, seed in (("a", 7), ("b", 7), ("c", 8)):
        assert run_babble(["--out", tmp_path / name, "--seed", seed, *TINY]) == 0
    a, b, c = (deterministic_part(tmp_path / n) for n in "abc")
    assert a == b
    assert a["phases"] != c["phases"]


def test_resume_after_sigkill_matches_the_uninterrupted_run(tmp_path):
    # blocks of two evaluations: checkpoints come at the end of each, a resumed run keeps the uninterrupted one's
    args = ["--movements", "1200", "--batch", "50", "--eval-points", "8", "--n-basis", "16", "--seed", "5",
            "--eval-batch", "2", "--no-progress"]
    assert run_babble(["--out", tmp_path / "whole", *args]) == 0

    run = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, str(BABBLE), "--out", str(run), *args], env=ENV,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    ckpt, seen = run / "checkpoint.pt", 0
    deadline = time.monotonic() + 240
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if ckpt.is_file():
                seen = int(torch.load(ckpt, weights_only=True)["movements"])
                if seen >= 300:  # well into the run, with evaluations still to come
                    proc.send_signal(signal.SIGKILL)
                    break
            time.sleep(0.01)
    finally:
        if proc.poll() is None and seen < 300:
            proc.kill()
        proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL, f"the run ended before it could be killed: {proc.stderr.read()}"
    assert 300 <= seen < 1200
    assert not (run / "metrics.json").exists()
    assert run_babble(["--out", run, *args]) == 2  # the folder is taken: it refuses to start over it

    assert run_babble(["--resume", run, "--no-progress"]) == 0
    assert deterministic_part(run) == deterministic_part(tmp_path / "whole")
    timing = json.loads((run / "metrics.json").read_text())["timing"]
    assert seen <= timing["resumed_from_movements"] < 1200
    assert not list(run.glob(".*.tmp"))


@pytest.mark.parametrize("block", [1, 3])
def test_checkpoint_every_controls_how_often_it_is_saved(block, tmp_path):
    # 4 evaluations (start + 3), then the final one; in blocks of 3 ([0, 1, 2], [3]) one at the end of each block
    # in which one was due
    counts = {1: ((1, 4 + 1), (2, 2 + 1), (0, 1)), 3: ((1, 2 + 1), (2, 1 + 1), (3, 2 + 1), (0, 1))}[block]
    for every, expected in counts:
        out = tmp_path / f"every{every}"
        assert run_babble(["--out", out, "--checkpoint-every", every, "--eval-batch", block, *TINY]) == 0
        assert json.loads((out / "metrics.json").read_text())["timing"]["checkpoints"] == expected
        saved = load_checkpoint(out / "checkpoint.pt")["config"]
        assert saved["checkpoint_every"] == every and saved["eval_batch"] == block


# ------------------------------------------------------------------------------------------------------
# the divergence guard
# ------------------------------------------------------------------------------------------------------


def test_nan_loss_stops_training_and_keeps_the_last_good_checkpoint(tmp_path, monkeypatch, capsys):
    original = babbling.Babbler.cycle

    def poisoned(self):
        q, dq, dx = original(self)
        if self.movements > 300:
            dx = dx * float("nan")
        return q, dq, dx

    monkeypatch.setattr(babbling.Babbler, "cycle", poisoned)
    out = tmp_path / "run"
    assert run_babble(["--out", out, "--eval-batch", "1", *TINY]) == 3  # a checkpoint at every evaluation
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "diverged" in lines[0] and "nan" in lines[0]
    assert "(200 movements) is kept" in lines[0]
    ckpt = load_checkpoint(out / "checkpoint.pt")
    assert ckpt["movements"] == 200
    assert all(bool(torch.isfinite(v).all()) for v in ckpt["net"].values())
    finger_and_net(ckpt)  # still a usable model
    assert not (out / "metrics.json").exists()


def test_non_finite_parameter_is_caught_at_the_evaluation():
    trainer = Trainer(tiny_config())
    trainer.step()
    with torch.no_grad():
        trainer.net.z[0, 0, 0, 0] = float("inf")
    with pytest.raises(DivergenceError, match=r"parameter\(s\) z hold NaN/inf after 100 movements"):
        trainer.evaluate()


def test_nan_loss_raises_divergence_error_in_the_library(monkeypatch):
    trainer = Trainer(tiny_config(learner="adam"))
    monkeypatch.setattr(trainer.learner, "step", lambda q, dq, dx, **_: torch.tensor(float("nan")))
    with pytest.raises(DivergenceError, match="loss is nan after 100 movements"):
        trainer.run()


# ------------------------------------------------------------------------------------------------------
# checkpoints
# ------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def adam_checkpoint(tmp_path_factory) -> tuple[Path, Trainer]:
    trainer = Trainer(tiny_config(learner="adam", movements=200, eval_points=1))
    trainer.run()
    path = tmp_path_factory.mktemp("ck") / "checkpoint.pt"
    save_checkpoint(path, trainer)
    return path, trainer


def test_checkpoint_holds_everything_and_loads_with_plain_weights_only(adam_checkpoint):
    path, trainer = adam_checkpoint
    ckpt = torch.load(path, weights_only=True)  # no allow-listed classes needed
    assert ckpt["format"] == checkpoint.FORMAT
    assert ckpt["config"]["learner"] == "adam" and ckpt["config"]["movements"] == 200
    assert ckpt["urdf_hash"] == Finger().urdf_hash and len(ckpt["urdf_hash"]) == 64
    assert type(ckpt["versions"]["torch"]) is str and ckpt["versions"]["torch"] == str(torch.__version__)
    assert ckpt["versions"]["cortex_ik"]
    assert ckpt["movements"] == 200 and len(ckpt["history"]) == 2 and ckpt["last_loss"] == trainer.last_loss
    # what only resuming needs is beside it, named with its sha256
    assert not set(checkpoint.RESUME_STATE_KEYS) & ckpt.keys()
    resume_file = path.parent / ckpt["resume"]["file"]
    assert resume_file.name == "checkpoint.resume-000000200.pt" and checkpoint.resume_files(path) == [resume_file]
    resume = torch.load(resume_file, weights_only=True)
    assert hashlib.sha256(resume_file.read_bytes()).hexdigest() == ckpt["resume"]["sha256"]
    assert torch.equal(resume["generator"], trainer.generator.get_state())
    assert resume["torch_rng_state"].dtype == torch.uint8
    assert resume["learner"]["optimizer"]["state"]  # Adam moments
    mask = os.umask(0)
    os.umask(mask)
    for f in (path, resume_file):
        assert f.stat().st_mode & 0o777 == 0o666 & ~mask  # as open() would make it, not mkstemp's 0600


def test_the_model_loads_without_its_resume_state_and_resuming_says_what_is_missing(tmp_path):
    from cortex_ik import DirectIK

    trainer = Trainer(tiny_config(movements=200, eval_points=1))
    trainer.run()
    path = tmp_path / "checkpoint.pt"
    save_checkpoint(path, trainer)
    first = checkpoint.resume_files(path)
    save_checkpoint(path, trainer)  # saved again: one resume file, the latest checkpoint's
    assert checkpoint.resume_files(path) == first
    resume_file = first[0]
    assert path.stat().st_size < resume_file.stat().st_size
    with pytest.raises(ValueError, match="is a resume file, which only resuming reads; load the model 'checkpoint.pt'"):
        load_checkpoint(resume_file)  # the resume file named instead of the model
    moved = resume_file.rename(tmp_path / "elsewhere.pt")
    DirectIK.from_checkpoint(path)  # using the model never reads it
    with pytest.raises(ValueError, match="cannot be resumed: its resume state .* is missing"):
        load_checkpoint(path, resume_state=True)
    with pytest.raises(ValueError, match="its resume state is not loaded"):
        Trainer.from_checkpoint(load_checkpoint(path))
    moved.write_bytes(moved.read_bytes()[:-1] + b"x")
    moved.rename(resume_file)
    with pytest.raises(ValueError, match="is not the resume state of"):
        load_checkpoint(path, resume_state=True)
    save_checkpoint(path, trainer, resume_state=False)
    assert checkpoint.resume_files(path) == []
    with pytest.raises(ValueError, match="was saved without its resume state"):
        load_checkpoint(path, resume_state=True)
    with pytest.raises(ValueError, match="cannot resume, it was saved without its resume state"):
        Trainer.from_checkpoint(load_checkpoint(path))


def test_a_format_3_checkpoint_with_its_state_inside_still_resumes(tmp_path):
    trainer = Trainer(tiny_config(movements=400, eval_points=2, eval_batch=1))
    trainer.run(on_checkpoint=lambda tr: tr.movements == 200 and save_checkpoint(tmp_path / "c.pt", tr))
    new = load_checkpoint(tmp_path / "c.pt", resume_state=True)
    old = {**{k: v for k, v in new.items() if k != "resume"}, "format": "cortex_ik.checkpoint/3"}
    torch.save(old, tmp_path / "old.pt")
    resumed = Trainer.from_checkpoint(load_checkpoint(tmp_path / "old.pt", resume_state=True))
    assert resumed.movements == 200
    resumed.run()
    for a, b in zip(resumed.history, trainer.history, strict=True):
        torch.testing.assert_close(a["reach_error_mm"], b["reach_error_mm"], rtol=0, atol=0)


def test_checkpoint_for_another_urdf_is_refused(adam_checkpoint, tmp_path):
    path, _ = adam_checkpoint
    ckpt = load_checkpoint(path, resume_state=True)
    other = tmp_path / "longer.urdf"
    other.write_text(DEFAULT_URDF.read_text().replace('xyz="0 0 0.026"', 'xyz="0 0 0.030"', 1))
    with pytest.raises(ValueError, match="is not the URDF this checkpoint was trained on"):
        finger_and_net(ckpt, urdf=other)
    ckpt["config"]["urdf"] = str(other)
    with pytest.raises(ValueError, match="is not the URDF this checkpoint was trained on"):
        Trainer.from_checkpoint(ckpt)


def test_damaged_checkpoints_are_value_errors(adam_checkpoint, tmp_path):
    path, _ = adam_checkpoint
    good = load_checkpoint(path)
    data = path.read_bytes()
    (tmp_path / "trunc.pt").write_bytes(data[:1000])
    with pytest.raises(ValueError, match="truncated or corrupt"):
        load_checkpoint(tmp_path / "trunc.pt")
    with pytest.raises(ValueError, match="no such file"):
        load_checkpoint(tmp_path / "none.pt")
    torch.save({**good, "format": "something/else"}, tmp_path / "fmt.pt")
    with pytest.raises(ValueError, match="is not a cortex_ik.checkpoint/4 file"):
        load_checkpoint(tmp_path / "fmt.pt")
    no_net = {k: v for k, v in good.items() if k != "net"}
    torch.save(no_net, tmp_path / "nonet.pt")
    with pytest.raises(ValueError, match="lacks net"):
        load_checkpoint(tmp_path / "nonet.pt")
    bad_w = {**good, "net": {**good["net"], "w": good["net"]["w"] * float("nan")}}
    with pytest.raises(ValueError, match="parameter w holds NaN/inf"):
        finger_and_net(bad_w)
    small = {**good, "net_args": {**good["net_args"], "n_basis": 8}}
    with pytest.raises(ValueError, match="network weights do not fit"):
        finger_and_net(small)
    with pytest.raises(ValueError, match="cannot resume, its resume state is not loaded"):
        Trainer.from_checkpoint(good)
    full = load_checkpoint(path, resume_state=True)
    no_state = {k: v for k, v in full.items() if k not in ("learner", "generator", "resume")}
    with pytest.raises(ValueError, match="cannot resume, it lacks learner, generator"):
        Trainer.from_checkpoint(no_state)
    with pytest.raises(ValueError, match="unknown field"):
        Trainer.from_checkpoint({**good, "config": {**good["config"], "bogus": 1}})


def test_a_crash_while_writing_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "file.bin"
    atomic_write_bytes(path, b"old")

    def crash(*_):
        raise OSError("disk full")

    monkeypatch.setattr(checkpoint.os, "fsync", crash)
    with pytest.raises(OSError, match="disk full"):
        atomic_write_bytes(path, b"new" * 1000)
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["file.bin"]
    with pytest.raises(ValueError, match="is a folder"):
        atomic_write_bytes(tmp_path, b"x")


def _same(a, b) -> bool:
    """Equal, bit for bit, through dicts and lists (NaN equals NaN)."""
    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and a.shape == b.shape and torch.equal(a.nan_to_num(7.0), b.nan_to_num(7.0))
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return isinstance(b, (list, tuple)) and len(a) == len(b) and all(map(_same, a, b))
    return a == b or (a != a and b != b)


def test_the_background_writer_saves_each_checkpoint_as_it_was_when_saved(tmp_path, monkeypatch):
    """CheckpointWriter: the files equal save_checkpoint's of the same moment although the trainer went on (and
    changed its tensors in place) while they were written; a failed write is raised by the next wait()."""
    from cortex_ik.checkpoint import CheckpointWriter, resume_files

    trainer = Trainer(tiny_config(movements=300, eval_points=3, batch=50, seed=2))
    trainer.run()
    save_checkpoint(tmp_path / "sync.pt", trainer)
    writer = CheckpointWriter(tmp_path / "bg.pt")
    gate = {"open": False}
    real = checkpoint._write_checkpoint

    def slow(*args):  # the write starts only after the trainer has moved on
        while not gate["open"]:
            time.sleep(0.01)
        real(*args)

    monkeypatch.setattr(checkpoint, "_write_checkpoint", slow)
    writer.save(trainer)
    for _ in range(2):
        trainer.step()  # babbles and re-solves in place: new postures, normal equations and weights
    gate["open"] = True
    writer.wait()
    assert writer.saved_movements == 300 and trainer.movements == 400
    sync = load_checkpoint(tmp_path / "sync.pt", resume_state=True)
    bg = load_checkpoint(tmp_path / "bg.pt", resume_state=True)
    for key in ("net", "learner", "babbler", "babbler_x", "history", "movements"):
        assert _same(bg[key], sync[key]), key
    assert [p.name for p in resume_files(tmp_path / "bg.pt")] == ["bg.resume-000000300.pt"]

    def crash(*_):
        raise OSError("disk full")

    monkeypatch.setattr(checkpoint, "_write_checkpoint", crash)
    writer.save(trainer)
    with pytest.raises(OSError, match="disk full"):
        writer.wait()
    writer.wait()  # raised once
    assert load_checkpoint(tmp_path / "bg.pt")["movements"] == 300  # the last complete checkpoint is kept


# ------------------------------------------------------------------------------------------------------
# babble.py: refusing to overwrite, and bad options
# ------------------------------------------------------------------------------------------------------


def test_existing_run_folder_is_not_overwritten_unless_asked(tmp_path, capsys):
    out = tmp_path / "run"
    assert run_babble(["--out", out, *TINY]) == 0
    before = (out / "metrics.json").read_bytes()
    capsys.readouterr()
    assert run_babble(["--out", out, *TINY, "--seed", "3"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "already exists" in err[0] and "--resume" in err[0] and "--overwrite" in err[0]
    assert (out / "metrics.json").read_bytes() == before
    assert run_babble(["--out", out, *TINY, "--seed", "3", "--overwrite"]) == 0
    assert (out / "metrics.json").read_bytes() != before
    assert len(list(out.glob("events.out.tfevents.*"))) == 2  # the old run's events are gone (one per writer)


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["--movements", "0"], "movements: expected a positive integer, got 0"),
        (["--batch", "-3"], "batch: expected a positive integer, got -3"),
        (["--n-basis", "0"], "n_basis: expected a positive integer"),
        (["--eval-points", "0"], "eval_points: expected a positive integer"),
        (["--checkpoint-every", "-1"], "checkpoint_every: expected an integer >= 0, got -1"),
        (["--seed", "-1"], "seed: expected an integer >= 0"),
        (["--lr", "nan", "--learner", "adam"], "lr: expected a finite positive number, got nan"),
        (["--device", "tpu:7"], "device"),
        (["--urdf", "/nonexistent/robot.urdf"], "urdf: no such file"),
        (["--tip", "rh_thtip"], "tip: link 'rh_thtip' is not in shadow_ff.urdf"),
        (["--movements", "ten"], "argument --movements: invalid int value"),
        (["--learner", "bfgs"], "argument --learner: invalid choice"),
        (["--limit-method", "mixed"], "argument --limit-method: invalid choice"),
        (["--solver-threads", "0"], "--solver-threads: expected a positive integer, got 0"),
        (["--limit-model", "exact"], "argument --limit-model: invalid choice"),
        (["--limit-model", "forward", "--no-forward-model"], "limit_model: 'forward' plans with the babbled forward"),
        (["--forward-basis", "0"], "forward_basis: expected a positive integer, got 0"),
        (["--forward-ridge", "0"], "forward_ridge: expected a finite positive number, got 0"),
        (["--resume", "EMPTY", "--forward-ridge", "1e-3"], "drop --forward-ridge"),
        (["--forward-kind", "velocity"], "argument --forward-kind: invalid choice"),
        (["--resume", "EMPTY", "--forward-kind", "position"], "drop --forward-kind"),
        (["--resume", "EMPTY", "--limit-model", "forward"], "drop --limit-model"),
        (["--resume", "EMPTY", "--limit-method", "replan"], "drop --limit-method"),
        (["--resume", "NOPE"], "--resume: no such run folder"),
        (["--resume", "FILE"], "--resume: expected a run folder, got the file"),
        (["--resume", "EMPTY"], "holds no checkpoint.pt"),
        (["--resume", "EMPTY", "--overwrite"], "at most one of them"),
        (["--resume", "EMPTY", "--seed", "3"], "drop --seed"),
        (["--resume", "EMPTY", "--eval-batch", "2"], "drop --eval-batch"),
        (["--eval-batch", "0"], "eval_batch: expected a positive integer, got 0"),
        (["--out", "FILE"], "is a file"),
    ],
)
def test_bad_babble_option_is_one_line_and_writes_nothing(argv, fragment, tmp_path, capsys):
    (tmp_path / "EMPTY").mkdir()
    (tmp_path / "FILE").write_text("x")
    argv = [str(tmp_path / a) if a in ("NOPE", "EMPTY", "FILE") else a for a in argv]
    if "--out" not in argv and "--resume" not in argv:
        argv = ["--out", str(tmp_path / "run"), *argv]
    assert run_babble([*argv, "--no-progress"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("babble.py: error:") and fragment in lines[0], lines
    assert not (tmp_path / "run").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["EMPTY", "FILE"] and not any((tmp_path / "EMPTY").iterdir())


def test_a_run_saved_without_its_resume_state_is_usable_but_refuses_to_resume(tmp_path, capsys):
    out = tmp_path / "run"
    assert run_babble(["--out", out, *TINY, "--no-resume-state"]) == 0
    assert (out / "checkpoint.pt").is_file() and not list(out.glob("checkpoint.resume-*"))
    before = sorted((p.name, p.stat().st_mtime_ns) for p in out.iterdir())
    capsys.readouterr()
    assert run_babble(["--resume", out, "--no-progress"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "was saved without its resume state" in lines[0], lines
    assert sorted((p.name, p.stat().st_mtime_ns) for p in out.iterdir()) == before  # nothing touched
    # the default keeps exactly one resume file, the last checkpoint's, and --overwrite removes it with the rest
    assert run_babble(["--out", out, *TINY, "--overwrite"]) == 0
    assert [p.name for p in out.glob("checkpoint.resume-*")] == ["checkpoint.resume-000000600.pt"]


def test_bad_option_from_the_command_line_has_no_traceback(tmp_path):
    proc = subprocess.run([sys.executable, str(BABBLE), "--out", str(tmp_path / "r"), "--movements", "-5"],
                          capture_output=True, text=True, timeout=120, env=ENV)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == ["babble.py: error: movements: expected a positive integer, got -5"]


# ------------------------------------------------------------------------------------------------------
# the robot file
# ------------------------------------------------------------------------------------------------------

_LIMIT = '<limit lower="-1" upper="1" effort="1" velocity="1"/>'


def _urdf(joints: str, links: str = "abc") -> str:
    return f'<robot name="r">{"".join(f"<link name={chr(34)}{k}{chr(34)}/>" for k in links)}{joints}</robot>'


def _joint(name, parent, child, kind="revolute", limit=_LIMIT) -> str:
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<axis xyz="0 0 1"/>{limit}</joint>')


@pytest.mark.parametrize(
    ("text", "tip", "fragment"),
    [
        (None, "c", "urdf: no such file"),
        ('<robot name="r"><link name="a"/', "c", "is not a valid URDF"),
        (_urdf(_joint("j1", "a", "b") + _joint("j2", "b", "c")), "d", "tip: link 'd' is not in"),
        (_urdf(_joint("j1", "a", "b") + _joint("j2", "b", "c", "prismatic")), "c", "joint 'j2' is prismatic"),
        (_urdf(_joint("j1", "a", "b") + _joint("j2", "b", "c", "continuous", "")), "c", "'j2' has no finite lower"),
        (_urdf(_joint("j1", "a", "b", limit="") + _joint("j2", "b", "c")), "c", "'j1' has no finite lower"),
        (_urdf(_joint("j1", "a", "c") + _joint("j2", "b", "c")), "c", "link 'c' is the child of joints"),
        (_urdf(_joint("j1", "a", "b") + _joint("j2", "b", "a")), "b", "the joints loop through"),
        (_urdf(_joint("j1", "a", "b"), "abc"), "b", "expected one root link"),
        (_urdf(_joint("j1", "a", "b", "fixed", "") + _joint("j2", "b", "c", "fixed", "")), "c", "no movable joint"),
    ],
    ids=["missing", "truncated", "no tip", "prismatic", "continuous", "no limits", "two parents", "loop",
         "two roots", "no joints"],
)
def test_bad_robot_files_are_value_errors(text, tip, fragment, tmp_path):
    path = tmp_path / "robot.urdf"
    if text is not None:
        path.write_text(text)
    with pytest.raises(ValueError, match=fragment.replace("(", r"\(")):
        Finger(path, tip)


def test_branching_tree_gives_the_serial_chain_to_the_tip(tmp_path):
    path = tmp_path / "tree.urdf"
    path.write_text(_urdf(_joint("j1", "a", "b") + _joint("j2", "b", "c") + _joint("j3", "b", "d"), "abcd"))
    assert Finger(path, "c").joint_names == ["j1", "j2"]
    assert Finger(path, "d").joint_names == ["j1", "j3"]


# ------------------------------------------------------------------------------------------------------
# library inputs
# ------------------------------------------------------------------------------------------------------


def test_unreachable_target_is_not_an_error(finger64):
    res = reach(finger64, PinvController(finger64), torch.tensor([[0.5, 0.5, 0.5], [0.033, 0.0, 0.25]],
                                                                 dtype=torch.float64))
    assert not bool(res.reached.any())
    for t in (res.q, res.x, res.error_mm, res.peak_joint_speed):
        assert bool(torch.isfinite(t).all())
    assert bool((finger64.lower <= res.final_q).all() & (res.final_q <= finger64.upper).all())


class _NaNController:
    name = "nan"

    def __call__(self, q):
        return torch.full((q.shape[0], q.shape[1], 3), float("nan"), dtype=q.dtype)


def test_controller_that_returns_nan_or_the_wrong_shape_is_a_value_error(finger64):
    target = torch.tensor([0.033, -0.05, 0.14], dtype=torch.float64)
    with pytest.raises(ValueError, match="controller: 'nan' produced NaN/inf"):
        reach(finger64, _NaNController(), target, max_duration=0.05)
    with pytest.raises(ValueError, match=r"controller: expected a \(1, 4, 3\) matrix"):
        reach(finger64, lambda q: torch.zeros(1, 3, 4, dtype=q.dtype), target)


@pytest.mark.parametrize(
    ("call", "fragment"),
    [
        (lambda f: f.fk(torch.tensor([0.0, float("nan"), 0.0, 0.0])), "q: expected finite values"),
        (lambda f: f.jacobian(torch.full((2, 4), float("inf"))), "q: expected finite values, got 8"),
        (lambda f: f.fk(torch.zeros(2, 3)), r"q: expected shape \(\.\.\., 4\)"),
        (lambda f: f.fk(torch.zeros(4, dtype=torch.int64)), "q: expected a floating-point tensor"),
        (lambda f: f.fk("0,0,0,0"), "q: expected a real-valued tensor"),
        (lambda f: babbling.Babbler(f, 0), "batch: expected a positive integer, got 0"),
        (lambda f: babbling.Babbler(f, True), "batch: expected a positive integer, got True"),
        (lambda f: babbling.Babbler(f, 4, q_init=torch.full((4,), float("nan"))), "q_init: expected finite"),
        (lambda f: babbling.Babbler(f, 4, step_rad="big"), "step_rad: expected a finite positive number"),
        (lambda f: reach(f, PinvController(f), torch.zeros(2, 3), q0=torch.zeros(3, 4)), r"q0: expected shape"),
    ],
)
def test_library_bad_inputs_are_value_errors(call, fragment, finger64):
    with pytest.raises(ValueError, match=fragment):
        call(finger64)
