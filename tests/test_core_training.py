"""Training end to end: a short seeded run reaches the targets; babble.py writes what DESIGN.md promises."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from cortex_ik.training import BabbleConfig, Trainer, phase_summary

ROOT = Path(__file__).resolve().parent.parent


def test_short_seeded_training_reaches_within_1mm():
    trainer = Trainer(BabbleConfig(movements=1000, batch=100, n_basis=32, eval_points=2, seed=3))
    summary = trainer.run()
    assert summary["final"]["reach_error_mm_mean"] <= 1.0
    assert float(trainer.history[-1]["reach_error_mm"].max()) <= 1.0
    assert trainer.history[0]["movements"] == 0 and trainer.history[-1]["movements"] == 1000
    # Babbling improved the model itself, not only the closed loop.
    assert trainer.history[-1]["inverse_error"] < trainer.history[0]["inverse_error"]
    # the time spent is counted per part, in this process only: a checkpoint does not carry it
    assert trainer.time_spent["learning_s"] > 0 and trainer.time_spent["evaluation_s"] > 0
    assert "time_spent" not in trainer.state_dict()
    resumed = Trainer(trainer.config)
    resumed.load_state_dict(trainer.state_dict())
    assert resumed.time_spent == {"babbling_s": 0.0, "learning_s": 0.0, "evaluation_s": 0.0}



@pytest.mark.parametrize("config", [dict(), dict(learner="adam", batch=50),
                                    dict(learner="lstsq-adam", switch_after=300)], ids=["lstsq", "adam", "lstsq-adam"])
def test_a_records_loss_is_the_next_minibatchs_under_the_evaluated_network_and_one_solve_per_point(config):
    """A URDF run's record's loss is the one the next step returns (the next minibatch under the network the record
    evaluates), drawn ahead without moving the babbling; the least-squares learner solves once per point."""
    cfg = BabbleConfig(movements=600, eval_points=5, n_basis=16, probe_size=16, seed=2, **config)
    trainer = Trainer(cfg)
    solves = []
    if cfg.learner == "lstsq":
        original = trainer.learner.solve
        trainer.learner.solve = lambda: solves.append(trainer.movements) or original()
    steps = {}
    trainer.run(on_step=lambda movements, loss: steps.setdefault(movements, float(loss)))
    records = trainer.history
    assert len(records) == 6
    for rec in records[:-1]:
        assert rec["loss"] == steps[rec["movements"] + cfg.batch]  # bit for bit, the start's too (no NaN)
    assert records[-1]["loss"] > 0
    if cfg.learner == "lstsq":
        assert solves == [r["movements"] for r in records[1:]]  # only at the points, none at the steps before
    # drawing ahead moved nothing: the same babbling and network as plain steps without any evaluation
    plain = Trainer(cfg)
    for _ in range(600 // cfg.batch):
        plain.step()
    plain.learner.sync()
    for (name, p), q in zip(plain.net.named_parameters(), trainer.net.parameters(), strict=True):
        assert torch.equal(p, q), name
    assert torch.equal(plain.babbler.q, trainer.babbler.q)
    assert torch.equal(plain.generator.get_state(), trainer.generator.get_state())

def test_phase_summary_pools_targets_and_points():
    hist = [{"movements": m, "reach_error_mm": torch.full((2,), float(m))} for m in (0, 10, 20, 30, 40, 50, 60)]
    ph = phase_summary(hist, 60)
    assert ph["early"]["mean_mm"] == 15.0 and ph["early"]["n"] == 4  # 10, 20; the 0 point is excluded
    assert ph["middle"]["mean_mm"] == 35.0 and ph["late"]["mean_mm"] == 55.0
    assert ph["late"]["sd_mm"] == pytest.approx(5.0)


def test_config_errors_name_the_field():
    for field, value in (("movements", 0), ("batch", -1), ("learner", "bfgs"), ("step_rad", float("nan"))):
        with pytest.raises(ValueError, match=field):
            BabbleConfig(**{field: value}).validate()


@pytest.fixture(scope="module")
def babble_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "r"
    cmd = [sys.executable, str(ROOT / "train" / "babble.py"), "--out", str(out), "--movements", "900",
           "--eval-points", "3", "--no-progress", "--seed", "1"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return out, proc


def test_babble_writes_metrics_checkpoint_and_figure(babble_run):
    out, proc = babble_run
    metrics = json.loads((out / "metrics.json").read_text())
    for phase in ("early", "middle", "late"):
        assert set(metrics["phases"][phase]) >= {"mean_mm", "sd_mm"}
    assert metrics["phases"]["late"]["mean_mm"] < 1.0
    assert (out / "checkpoint.pt").stat().st_size > 0
    assert (out / "center_out.png").stat().st_size > 10_000
    assert "paper" in proc.stdout and "late" in proc.stdout
    # where the run's time went: babbling, learning and evaluations, within the run's wall time, printed too
    timing = metrics["timing"]
    spent = [timing[k] for k in ("babbling_s", "learning_s", "evaluation_s")]
    assert min(spent) >= 0 and timing["learning_s"] > 0 and timing["evaluation_s"] > 0
    assert sum(spent) <= timing["wall_time_s"]
    assert "learning" in proc.stdout and "evaluations" in proc.stdout


def test_tensorboard_events_hold_the_tags(babble_run):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out, _ = babble_run
    acc = EventAccumulator(str(out), size_guidance={"scalars": 0, "images": 0})
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    for tag in ("reach_error_mm/all", "reach_error_mm/back", "reach_error_mm/middle", "reach_error_mm/front",
                "reach_error_mm/open_loop", "inverse_error/jg_minus_i", "babbling/loss",
                "phase/early_mean_mm", "phase/late_sd_mm"):
        assert tag in tags, tag
    steps = [e.step for e in acc.Scalars("reach_error_mm/all")]
    assert steps[0] == 0 and steps[-1] == 900 and len(steps) == 4
    assert "figures/center_out" in acc.Tags()["images"]
    errs = [e.value for e in acc.Scalars("reach_error_mm/all")]
    assert errs[-1] < errs[0]


def test_babble_bad_flag_is_one_line_error(tmp_path):
    proc = subprocess.run([sys.executable, str(ROOT / "train" / "babble.py"), "--out", str(tmp_path / "x"),
                           "--urdf", str(tmp_path / "missing.urdf")], capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr
    assert "urdf: no such file" in proc.stderr.strip().splitlines()[-1]
