"""A tiny run of eval/bench.py: every section runs and the JSON holds what the table prints."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
import torch

from conftest import load_script
from cortex_ik.checkpoint import save_checkpoint
from cortex_ik.hand import SHADOW_HAND_URDF, Hand
from cortex_ik.ik import DirectIK
from cortex_ik.training import BabbleConfig, Trainer

BENCH = Path(__file__).resolve().parent.parent / "eval" / "bench.py"


def load_bench():
    return load_script(BENCH, "bench")


@pytest.fixture(scope="module")
def hand_checkpoint(tmp_path_factory) -> Path:
    """A small trained Shadow hand (its checkpoint): enough for the layer to stream, fast to build."""
    trainer = Trainer(BabbleConfig(urdf=str(SHADOW_HAND_URDF), movements=200, eval_points=1, probe_size=16,
                                   n_basis=16))
    trainer.run()
    path = tmp_path_factory.mktemp("hand") / "checkpoint.pt"
    save_checkpoint(path, trainer)
    return path


def run_bench(bench, argv: list[str]) -> int:
    """``bench.main(argv)``, restoring torch's thread count it sets."""
    threads = torch.get_num_threads()
    try:
        return bench.main(argv)
    finally:
        torch.set_num_threads(threads)


def test_tiny_bench_run_writes_every_section(tmp_path, capsys):
    bench = load_bench()
    out = tmp_path / "bench.json"
    rc = run_bench(bench, ["--out", str(out), "--goals", "24", "--movements", "200", "--eval-points", "2",
                           "--cycles", "2", "--repeats", "1", "--grad-batch", "3", "--threads", "1", "--no-memory",
                           "--hand-frames", "16", "--dex-frames", "4", "--stream-frames", "6"])
    assert rc == 0
    result = json.loads(out.read_text())
    printed = capsys.readouterr().out
    assert {r["learner"] for r in result["babbling"]} == {"lstsq", "adam", "sgd"}
    assert {r["context"] for r in result["babbling"]} == {"shared", "per-(i,j)"}
    assert all(r["movements_per_s"] > 0 for r in result["babbling"])
    assert [r["learner"] for r in result["training"]] == ["lstsq", "lstsq", "adam", "sgd"]
    methods = [r["method"] for r in result["ik"]]
    assert len(methods) == 8 and any("PseudoInverseIK, 10 restarts" in m for m in methods)
    for row in result["ik"]:
        assert row["goals"] == 24 and row["goals_per_s"] > 0 and row["peak_mib"] is None
        assert 0.0 <= row["within_0.01mm"] <= row["within_0.1mm"] <= 1.0
        assert row["method"] in printed
    assert result["ik"][0]["method"].startswith("DirectIK defaults")
    grads = {(r["mode"], r["gradient"]): r for r in result["gradients"]}
    assert grads[("solve", "unrolled")]["fd_rel_err_median"] < 1e-5
    assert {r["op"] for r in result["hot_paths"]} == {"fk", "jacobian", "G(q)"}
    hand = result["hand_training"]
    assert [f["tip"] for f in hand["fingers"]] == ["rh_fftip", "rh_mftip", "rh_rftip", "rh_lftip", "rh_thtip"]
    assert hand["wall_s"] > 0 and hand["one_finger_wall_s"] > 0
    methods = [r["method"] for r in result["hand_ik"]["rows"]]
    assert methods[0].startswith("DirectIK defaults") and any("one solve per finger" in m for m in methods)
    for row in result["hand_ik"]["rows"]:
        assert row["frames_per_s"] > 0 and 0.0 <= row["within_0.01mm"] <= row["within_0.1mm"] <= 1.0
    try:  # dex-retargeting is an optional extra: its rows appear when it is installed, a note when it is not
        import dex_retargeting.optimizer  # noqa: F401

        assert any(m.startswith("dex-retargeting") for m in methods)
    except ImportError:
        assert "not installed" in result["hand_ik"]["dex_note"]
    assert result["sections"] == list(bench.SECTION_NAMES)
    stream = result["stream"]  # streamed on the hand section 6 trained, through its checkpoint
    assert stream["frames"] == 6 and stream["rows"][0]["method"].startswith("DirectIK defaults")
    assert all(row["method"] in printed for row in stream["rows"])


def test_peak_bytes_sees_the_largest_live_set():
    bench = load_bench()

    def work():
        a = torch.zeros(1_000_000, dtype=torch.float64)  # 8 MB
        b = a + 1.0  # 16 MB live
        del a
        c = b * 2.0  # 16 MB live again
        return float(c.sum())

    peak = bench.peak_bytes(work, torch.device("cpu"))
    assert 15.9e6 <= peak <= 17e6


def test_bad_arguments_exit_with_a_one_line_error(capsys):
    bench = load_bench()
    with pytest.raises(SystemExit):
        bench.parse_args(["--goals", "many"])
    with pytest.raises(ValueError, match="--goals"):
        bench.main(["--goals", "0"])
    with pytest.raises(ValueError, match="--skip-training"):
        bench.main(["--skip-training"])
    with pytest.raises(ValueError, match="--sections: the sections ik need --checkpoint"):
        bench.main(["--sections", "ik", "stream"])
    with pytest.raises(ValueError, match="--stream-frames"):
        bench.main(["--stream-frames", "0"])
    with pytest.raises(SystemExit):
        bench.parse_args(["--sections", "everything"])
    assert bench.run_cli(bench.main, bench.PROG, ["--goals", "0"]) == 2


def test_threshold_points_separate_a_first_dip_from_staying_below():
    bench = load_bench()
    curve = [{"movements": m, "err": e} for m, e in ((0, 14.0), (100, 0.3), (400, 1.5), (700, 0.001), (1000, 0.001))]
    first, stays = bench._threshold_points(curve, 0.4)
    assert first["movements"] == 100 and stays["movements"] == 700
    assert bench._threshold_points(curve, 1e-6) == (None, None)
    curve[-1]["err"] = 0.5  # ends above: it never stays below
    assert bench._threshold_points(curve, 0.4)[1] is None


def test_training_time_splits_evaluations_from_babbling_by_the_trainers_callbacks(monkeypatch):
    """Evaluations run from the last update's on_step (or the start) to the on_eval calls after it: a fake clock and
    a fake trainer that evaluates for 5 ticks and updates for 1 must give exactly 10 evaluation ticks of 13; a point's
    time is when training reached it (the start's: 0). In a block (both points evaluated at the end, 6 ticks), the
    same split, and the points keep the times they were reached at."""
    bench = load_bench()
    clock = [0.0]
    monkeypatch.setattr(bench.time, "perf_counter", lambda: clock[0])

    class FakeTrainer:
        def __init__(self, block: bool):
            self.block = block

        def run(self, *, on_eval, on_step):
            if not self.block:
                clock[0] += 5.0  # the evaluation at the start
                on_eval({"movements": 0, "err": 9.0})
            for m in (1, 2, 3):
                clock[0] += 1.0
                on_step(m, None)
            clock[0] += 6.0 if self.block else 5.0
            if self.block:
                on_eval({"movements": 0, "err": 9.0})
            on_eval({"movements": 3, "err": 0.5})

    curve, wall, eval_s = bench.timed_run(FakeTrainer(False), lambda rec: rec["err"])
    assert (wall, eval_s) == (13.0, 10.0)
    assert [(p["movements"], p["err"], p["babble_s"], p["wall_s"]) for p in curve] == [(0, 9.0, 0.0, 0.0),
                                                                                       (3, 0.5, 3.0, 8.0)]
    clock[0] = 0.0
    curve, wall, eval_s = bench.timed_run(FakeTrainer(True), lambda rec: rec["err"])
    assert (wall, eval_s) == (9.0, 6.0)
    assert [(p["movements"], p["babble_s"], p["wall_s"]) for p in curve] == [(0, 0.0, 0.0), (3, 3.0, 3.0)]


def stream_rows(bench, checkpoint: Path, tmp_path: Path) -> tuple[dict, str]:
    out = tmp_path / "stream.json"
    assert run_bench(bench, ["--sections", "stream", "--hand-checkpoint", str(checkpoint), "--stream-frames", "20",
                             "--repeats", "1", "--threads", "1", "--out", str(out)]) == 0
    return json.loads(out.read_text()), out


def test_stream_section_streams_directik_and_mink_on_the_same_frames(hand_checkpoint, tmp_path, capsys):
    pytest.importorskip("mink")
    pytest.importorskip("daqp")
    bench = load_bench()
    result, _ = stream_rows(bench, hand_checkpoint, tmp_path)
    assert result["sections"] == ["stream"] and "ik" not in result and "hand_ik" not in result
    rows = result["stream"]["rows"]
    assert [r["method"][:8] for r in rows] == ["DirectIK", "DirectIK", "mink sol"]
    assert result["stream"]["mink_note"] is None
    keys = {"frames", "frames_per_s", "x_directik", "iterations_per_frame", "max_iterations", "within_0.01mm",
            "within_0.1mm", "median_error_mm", "max_error_mm"}
    for row in rows:
        assert keys <= row.keys() and row["frames"] == 20 and row["frames_per_s"] > 0
        assert 0.0 <= row["within_0.01mm"] <= row["within_0.1mm"] <= 1.0
        assert row["median_error_mm"] <= row["max_error_mm"]
    mink_row = rows[2]
    # The first frame is not the start posture, so mink iterates; on this smooth path it converges well within its
    # 20 iterations, and the URDF's FK of its answer (qpos mapped back by joint name, targets moved into MuJoCo's
    # world and back) must then be within its 1e-5 m stop tolerance at every fingertip.
    assert 1.0 <= mink_row["iterations_per_frame"] and mink_row["max_iterations"] < bench.MINK_MAX_ITERATIONS
    assert mink_row["max_error_mm"] <= bench.MINK_TOL_M * 1e3 and mink_row["within_0.01mm"] == 1.0
    assert rows[0]["iterations_per_frame"] is None and rows[0]["x_directik"] == 1.0
    assert "Streaming, B = 1" in capsys.readouterr().out


def test_stream_section_without_mink_keeps_the_directik_row_and_says_how_to_install(hand_checkpoint, tmp_path,
                                                                                     monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "mink", None)  # `import mink` now raises ImportError
    bench = load_bench()
    result, _ = stream_rows(bench, hand_checkpoint, tmp_path)
    rows = result["stream"]["rows"]
    assert len(rows) == 2 and rows[0]["method"].startswith("DirectIK defaults") and rows[0]["frames"] == 20
    assert "mink's stopping rule" in rows[1]["method"] and rows[1]["max_error_mm"] <= bench.MINK_TOL_M * 1e3
    assert 'pip install -e ".[bench]"' in result["stream"]["mink_note"]
    notes = [line for line in capsys.readouterr().out.splitlines() if line.startswith("note:")]
    assert len(notes) == 1 and "mink is not installed" in notes[0]


def test_directik_stream_warm_starts_each_frame_from_the_last_answer(hand_checkpoint):
    bench = load_bench()
    layer = DirectIK.from_checkpoint(hand_checkpoint)
    target = bench.stream_frames(layer.hand, layer.q0, 5, seed=0)  # (5, F, 3)
    q = bench.directik_stream(layer, [target[k:k + 1] for k in range(5)])
    assert q.shape == (5, layer.n_joints)
    with torch.no_grad():
        torch.testing.assert_close(q[0], layer(target[:1], q0=layer.q0)[0])
        torch.testing.assert_close(q[3], layer(target[3:4], q0=q[2])[0])


def test_mink_runs_only_on_an_mjcf_of_the_same_hand():
    mujoco = pytest.importorskip("mujoco")
    bench = load_bench()
    hand = Hand(dtype=torch.float64)
    start = hand.pack((hand.lower + hand.upper) / 2)
    model, note = bench.mjcf_of(mujoco, hand, start, bench.SHADOW_HAND_MJCF)
    assert model is not None and note is None
    first_finger = Hand(tips=["rh_fftip"], dtype=torch.float64)  # fewer joints than the MJCF moves
    model, note = bench.mjcf_of(mujoco, first_finger, first_finger.pack(first_finger.lower), bench.SHADOW_HAND_MJCF)
    assert model is None and "does not model this hand" in note
