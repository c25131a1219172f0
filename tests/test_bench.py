"""A tiny run of eval/bench.py: every section runs and the JSON holds what the table prints."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from conftest import load_script

BENCH = Path(__file__).resolve().parent.parent / "eval" / "bench.py"


def load_bench():
    return load_script(BENCH, "bench")


def test_tiny_bench_run_writes_every_section(tmp_path, capsys):
    bench = load_bench()
    out = tmp_path / "bench.json"
    threads = torch.get_num_threads()
    try:
        rc = bench.main(["--out", str(out), "--goals", "24", "--movements", "200", "--eval-points", "2",
                         "--cycles", "2", "--repeats", "1", "--grad-batch", "3", "--threads", "1", "--no-memory",
                         "--hand-frames", "16", "--dex-frames", "4"])
    finally:
        torch.set_num_threads(threads)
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


def test_threshold_points_separate_a_first_dip_from_staying_below():
    bench = load_bench()
    curve = [{"movements": m, "err": e} for m, e in ((0, 14.0), (100, 0.3), (400, 1.5), (700, 0.001), (1000, 0.001))]
    first, stays = bench._threshold_points(curve, 0.4)
    assert first["movements"] == 100 and stays["movements"] == 700
    assert bench._threshold_points(curve, 1e-6) == (None, None)
    curve[-1]["err"] = 0.5  # ends above: it never stays below
    assert bench._threshold_points(curve, 0.4)[1] is None
