"""The hand pipeline end to end: training every finger in one run, checkpoints, eval/reach.py and DirectIK on hands.

Small, self-made robots keep it fast: the toy two-finger hand with a mimic joint, the shipped Shadow hand on a
short budget, and a 7-joint arm (any serial chain trains, evaluates and reaches, with a start posture by name).
"""

from __future__ import annotations

import csv
import json

import pytest
import torch

from conftest import DATA, load_script
from cortex_ik import protocol
from cortex_ik.checkpoint import hand_and_net, load_checkpoint, save_checkpoint
from cortex_ik.hand import SHADOW_HAND_URDF, Hand
from cortex_ik.ik import DirectIK
from cortex_ik.reach import DirectController, PinvController, reach
from cortex_ik.training import BabbleConfig, Trainer

ROOT = DATA.parent.parent
TOY = DATA / "toy_hand.urdf"
ARM = DATA / "arm7.urdf"
babble_script = load_script(ROOT / "train" / "babble.py", "babble_script_hands")
reach_script = load_script(ROOT / "eval" / "reach.py", "reach_script_hands")


@pytest.fixture(scope="module")
def toy_trainer() -> Trainer:
    trainer = Trainer(BabbleConfig(urdf=str(TOY), tips=("a_tip", "b_tip"), movements=2000, eval_points=3,
                                   n_basis=24))
    trainer.run()
    return trainer


@pytest.fixture(scope="module")
def toy_checkpoint(toy_trainer, tmp_path_factory):
    path = tmp_path_factory.mktemp("toy") / "checkpoint.pt"
    save_checkpoint(path, toy_trainer, metrics=toy_trainer.summary())
    return path


# ------------------------------------------------------------------------------------------------- training
def test_every_finger_of_a_hand_learns_in_one_run(toy_trainer):
    summary = toy_trainer.summary()
    assert set(summary["fingers"]) == {"a_tip", "b_tip"}
    for tip, row in summary["fingers"].items():
        assert row["final"]["reached"] == 18, tip
        assert row["phases"]["late"]["mean_mm"] < 0.05, tip
        assert row["final"]["inverse_error"] < 1.0, tip
    pooled = torch.cat([rec["reach_error_mm"].reshape(-1) for rec in toy_trainer.history[1:]])
    assert summary["phases"]["late"]["n"] + summary["phases"]["middle"]["n"] + summary["phases"]["early"]["n"] \
        == pooled.numel()
    # the toy hand is not a Shadow hand: its targets are the fingertips of seeded postures around the start
    assert toy_trainer.evaluator.planes == [["posture"] * 18, ["posture"] * 18]


def test_the_mimic_follower_never_moves_on_its_own(toy_trainer):
    ev = toy_trainer.evaluator
    result = reach(toy_trainer.hand, DirectController(toy_trainer.net), ev.targets, ev.q0)
    a = toy_trainer.hand.fingers[0]
    qp = a.path_angles(result.final_q[:, 0, : a.n_joints])  # (18, 3): a1, a2, a3
    torch.testing.assert_close(qp[:, 2], 0.8 * qp[:, 1] + 0.05, rtol=0, atol=1e-15)
    assert bool((qp[:, 2] <= 1.0 + 1e-12).all())  # the narrowed driver range keeps the follower in its limits


def test_a_hand_checkpoint_round_trips(toy_trainer, toy_checkpoint):
    ckpt = load_checkpoint(toy_checkpoint)
    assert ckpt["tips"] == ["a_tip", "b_tip"] and ckpt["base"] == "palm"
    assert ckpt["joint_names"] == ["a1", "a2", "0", "1", "2"]
    hand, net, q0 = hand_and_net(ckpt)
    q = toy_trainer.evaluator.probe[:5]
    torch.testing.assert_close(net(q), toy_trainer.net(q), rtol=0, atol=0)
    torch.testing.assert_close(q0, toy_trainer.q0, rtol=0, atol=0)


def test_a_format_1_checkpoint_still_loads(tmp_path):
    """A one-finger checkpoint written before hands (no finger axis, one ``tip``) loads as a one-tip hand."""
    trainer = Trainer(BabbleConfig(movements=200, eval_points=1, n_basis=8))
    trainer.run()
    old_net = {k: v[0] if k != "joint_mask" else v for k, v in trainer.net.state_dict().items() if k != "joint_mask"}
    config = {k: v for k, v in trainer.summary()["config"].items() if k not in ("tips", "base", "start")}
    config["tip"] = "rh_fftip"
    old = {"format": "cortex_ik.checkpoint/1", "config": config, "net": old_net,
           "net_args": {"n_basis": 8, "shared_context": True, "width": 1.0}, "urdf_hash": trainer.hand.urdf_hash,
           "tip": "rh_fftip", "joint_names": trainer.hand.joint_names}
    torch.save(old, tmp_path / "old.pt")
    hand, net, q0 = hand_and_net(load_checkpoint(tmp_path / "old.pt"))
    assert hand.tips == ["rh_fftip"] and net.chain_shape == (1,)
    q = trainer.evaluator.probe[:4]
    torch.testing.assert_close(net(q), trainer.net(q), rtol=0, atol=0)
    layer = DirectIK.from_checkpoint(tmp_path / "old.pt")
    assert layer(torch.tensor([0.033, -0.05, 0.14], dtype=torch.float64)).shape == (4,)


def test_the_shadow_hand_trains_every_finger_and_logs_each(tmp_path, capsys):
    out = tmp_path / "hand"
    assert babble_script.cli(["--urdf", str(SHADOW_HAND_URDF), "--movements", "600", "--eval-points", "2",
                              "--n-basis", "16", "--out", str(out), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "rh_thtip" in printed  # the per-finger table
    table = printed.split("forward model (babbled alongside")[1]  # the position model it plans with, measured
    assert all(f"  {tip}" in table for tip in ("rh_fftip", "rh_mftip", "rh_rftip", "rh_lftip", "rh_thtip"))
    assert babble_script.cli(["--urdf", str(SHADOW_HAND_URDF), "--movements", "300", "--eval-points", "1",
                              "--n-basis", "8", "--forward-kind", "displacement", "--out", str(tmp_path / "small"),
                              "--no-progress"]) == 0
    assert "forward model" not in capsys.readouterr().out  # 16 units only to plan with: not measured, no heading
    metrics = json.loads((out / "metrics.json").read_text())
    tips = ["rh_fftip", "rh_mftip", "rh_rftip", "rh_lftip", "rh_thtip"]
    assert list(metrics["fingers"]) == tips
    for tip in tips:
        assert set(metrics["fingers"][tip]["phases"]) == {"early", "middle", "late"}
    assert (out / "hand.png").stat().st_size > 10_000
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(out)).Reload()
    scalars = set(events.Tags()["scalars"])
    assert {f"reach_error_mm/{t}" for t in tips} | {"reach_error_mm/all", "forward_model/without_vision_mm"} <= scalars
    assert {"corrected/reach_error_mm", "corrected/open_loop_mm"} <= scalars  # G corrected by the forward model
    corrected = printed.split("G corrected by the forward model")[1]
    assert all(f"  {tip}" in corrected for tip in tips)
    assert "without vision" in table  # the forward-model table's column
    assert "figures/hand" in events.Tags()["images"]
    ckpt = load_checkpoint(out / "checkpoint.pt")
    start = dict(zip(ckpt["joint_names"], ckpt["start_rad"].tolist(), strict=True))
    assert start["rh_LFJ5"] == 0.0 and abs(start["rh_THJ4"] - 35 * torch.pi / 180) < 1e-12
    assert abs(start["rh_RFJ2"] - 60 * torch.pi / 180) < 1e-12


def test_start_by_joint_name_and_a_seven_joint_arm(tmp_path):
    """Any joint count trains, evaluates and reaches; at mid-range the arm is straight, so it starts bent."""
    out = tmp_path / "arm"
    assert babble_script.cli(["--urdf", str(ARM), "--tip", "tool", "--start", "A2=30,A4=-60,A6=40",
                              "--movements", "1500", "--eval-points", "2", "--n-basis", "32", "--out", str(out),
                              "--no-progress"]) == 0
    ckpt = load_checkpoint(out / "checkpoint.pt")
    assert ckpt["joint_names"] == [f"A{i}" for i in range(1, 8)]
    start = ckpt["start_rad"]
    torch.testing.assert_close(start[[1, 3, 5]], torch.tensor([30.0, -60.0, 40.0], dtype=torch.float64).deg2rad())
    assert float(start[[0, 2, 4, 6]].abs().max()) == 0.0  # not named: the middle of the range
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["fingers"]["tool"]["final"]["reached"] >= 16
    targets = tmp_path / "t.csv"
    hand, _, q0 = hand_and_net(ckpt)
    near = hand.fk(q0 + 0.05)[0]
    targets.write_text("x,y,z\n" + ",".join(map(repr, near.tolist())) + "\n")
    assert reach_script.cli(["--checkpoint", str(out / "checkpoint.pt"), "--targets", str(targets), "--out",
                             str(tmp_path / "o.csv"), "--start", "A2=35"]) == 0
    with (tmp_path / "o.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0])[:10] == ["x", "y", "z", "A1", "A2", "A3", "A4", "A5", "A6", "A7"]
    assert rows[0]["reached"] == "true"


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["--tip", "a_tip,nope"], "tip: link 'nope' is not in toy_hand.urdf"),
        (["--tip", "a_tip,a_tip"], "tips: a_tip given more than once"),
        (["--tip", "a_tip,b_tip", "--start", "a9=3"], "--start: 'a9' is not an actuated joint"),
        (["--tip", "a_tip,b_tip", "--start", "a1=80"], "--start: a1 = 80° is outside its limits"),
        (["--tip", "a_tip,b_tip", "--start", "a3=10"], "--start: 'a3' is not an actuated joint"),
    ],
    ids=["unknown tip", "duplicate tips", "unknown joint", "outside limits", "mimic joint"],
)
def test_bad_hand_options_fail_in_one_line_and_write_nothing(argv, fragment, tmp_path, capsys):
    out = tmp_path / "run"
    assert babble_script.cli(["--urdf", str(TOY), "--movements", "100", "--out", str(out), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err and len(err.splitlines()) == 1
    assert not out.exists()


# --------------------------------------------------------------------------------------------------- reach.py
def test_reach_script_on_a_hand(toy_trainer, toy_checkpoint, tmp_path):
    hand, ev = toy_trainer.hand, toy_trainer.evaluator
    rows = ["tip,x,y,z"]
    for f, tip in enumerate(hand.tips):
        for k in (0, 5):
            rows.append(tip + "," + ",".join(map(repr, ev.targets[k, f].tolist())))
    rows.append("b_tip,0.5,0.5,0.5")  # far outside: not an error
    targets = tmp_path / "t.csv"
    targets.write_text("\n".join(rows) + "\n")
    out = tmp_path / "o.csv"
    assert reach_script.cli(["--checkpoint", str(toy_checkpoint), "--targets", str(targets), "--out", str(out)]) == 0
    with out.open() as fh:
        reader = csv.DictReader(fh)
        header, table = reader.fieldnames, list(reader)
    assert header == ["tip", "x", "y", "z", "a1", "a2", "0", "1", "2", "tip_x", "tip_y", "tip_z", "error_mm",
                      "reached", "steps", "peak_joint_speed"]
    assert [r["reached"] for r in table] == ["true"] * 4 + ["false"]
    q0 = hand.pack(ev.q0)
    for row in table[:2]:  # finger a reaches; finger b keeps its start angles
        assert [float(row[j]) for j in ("0", "1", "2")] == pytest.approx(q0[2:].tolist(), abs=0)
    for row in table:
        tip = torch.tensor([float(row[c]) for c in ("tip_x", "tip_y", "tip_z")], dtype=torch.float64)
        target = torch.tensor([float(row[c]) for c in ("x", "y", "z")], dtype=torch.float64)
        assert float(row["error_mm"]) == pytest.approx(float((tip - target).norm()) * 1000, rel=1e-9)


@pytest.mark.parametrize(
    "rows, fragment",
    [
        (["x,y,z", "0.01,0.02,0.1"], "has no 'tip' column; a hand of 2 fingers needs one"),
        (["tip,x,y,z", "c_tip,0.01,0.02,0.1"], "row 2, tip 'c_tip' is not a fingertip of this hand"),
        (["tip,x,y,z", ",0.01,0.02,0.1"], "row 2 of"),
    ],
    ids=["no tip column", "unknown tip", "empty tip"],
)
def test_reach_script_refuses_bad_hand_targets(rows, fragment, toy_checkpoint, tmp_path, capsys):
    targets = tmp_path / "t.csv"
    targets.write_text("\n".join(rows) + "\n")
    out = tmp_path / "o.csv"
    assert reach_script.cli(["--checkpoint", str(toy_checkpoint), "--targets", str(targets), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_pinv_baseline_on_a_hand_without_a_checkpoint(tmp_path):
    hand = Hand(dtype=torch.float64)
    q0 = protocol.default_start(hand)
    x = hand.fk(q0 + 0.05 * hand.joint_mask)  # every finger a little flexed
    rows = ["tip,x,y,z"] + [f"{t}," + ",".join(map(repr, x[f].tolist())) for f, t in enumerate(hand.tips)]
    (tmp_path / "t.csv").write_text("\n".join(rows) + "\n")
    assert reach_script.cli(["--controller", "pinv", "--urdf", str(SHADOW_HAND_URDF), "--targets",
                             str(tmp_path / "t.csv"), "--out", str(tmp_path / "o.csv")]) == 0
    with (tmp_path / "o.csv").open() as fh:
        assert [r["reached"] for r in csv.DictReader(fh)] == ["true"] * 5


# ---------------------------------------------------------------------------------------------------- DirectIK
def test_directik_on_whole_hand_frames(toy_trainer, toy_checkpoint):
    layer = DirectIK.from_checkpoint(toy_checkpoint)
    assert layer.tips == ["a_tip", "b_tip"] and layer.joint_names == ["a1", "a2", "0", "1", "2"]
    hand, ev = layer.hand, toy_trainer.evaluator
    frames = ev.targets[:10]  # (10, F, 3)
    q = layer(frames)
    assert q.shape == (10, 5)
    err = (hand.fk(hand.unpack(q)) - frames).norm(dim=-1) * 1000
    assert float(err.detach().max()) < 0.05
    q_move = layer(frames, mode="movement")
    expected = reach(hand, DirectController(layer.net), frames, hand.unpack(layer.q0)).final_q
    torch.testing.assert_close(q_move, hand.pack(expected), rtol=0, atol=1e-12)
    one = layer(frames[0])
    torch.testing.assert_close(one, q[0], rtol=0, atol=1e-14)
    with pytest.raises(ValueError, match=r"target: expected shape \(B, 2, 3\) or \(2, 3\)"):
        layer(torch.zeros(4, 3, 3, dtype=torch.float64))


def test_directik_hand_gradients_pass_gradcheck(toy_trainer):
    hand, net = toy_trainer.hand, toy_trainer.net
    layer = DirectIK(hand, net, solve_steps=3)
    frames = toy_trainer.evaluator.targets[:2].clone().requires_grad_(True)
    assert torch.autograd.gradcheck(lambda x: layer(x), (frames,), atol=1e-7)


def test_directik_never_moves_the_callers_modules(toy_trainer):
    hand, net = toy_trainer.hand, toy_trainer.net
    layer = DirectIK(hand, net, dtype=torch.float32)
    assert hand.lower.dtype == torch.float64 and net.w.dtype == torch.float64
    assert layer.plant.lower.dtype == torch.float32 and layer.net.w.dtype == torch.float32
    shared = DirectIK(hand, net)
    assert shared.plant is hand and shared.net is net


def test_a_hand_reach_equals_each_finger_alone(toy_trainer):
    """Batching the fingers changes nothing: each finger's reach is its own."""
    hand, net, ev = toy_trainer.hand, toy_trainer.net, toy_trainer.evaluator
    together = reach(hand, PinvController(hand), ev.targets, ev.q0)
    for f, finger in enumerate(hand.fingers):
        n = finger.n_joints
        alone = reach(finger, PinvController(finger), ev.targets[:, f], ev.q0[f, :n])
        torch.testing.assert_close(together.error_mm[:, f], alone.error_mm, rtol=0, atol=1e-9)
    learned = reach(hand, DirectController(net), ev.targets, ev.q0)
    for f, finger in enumerate(hand.fingers):
        n = finger.n_joints
        alone = reach(finger, DirectController(net.finger(f)), ev.targets[:, f], ev.q0[f, :n])
        torch.testing.assert_close(learned.final_q[..., f, :n], alone.final_q, rtol=0, atol=1e-9)
