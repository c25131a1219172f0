"""Perturbations of the loop (clamps, jams, pushes, tools, growth, delay, noise, rotation, jumps) and path tracking."""

from __future__ import annotations

import csv
import math

import pytest
import torch

from conftest import DATA, babble, load_script, shadow_closed_form
from cortex_ik import perturb as P
from cortex_ik import protocol
from cortex_ik.checkpoint import save_checkpoint
from cortex_ik.ik import DirectIK
from cortex_ik.reach import DirectController, PinvController, ReachSettings, go_signal, reach
from cortex_ik.tracking import check_path, shape_path, track
from cortex_ik.training import BabbleConfig, Trainer

ROOT = DATA.parent.parent
reach_script = load_script(ROOT / "eval" / "reach.py", "reach_script_perturb")
track_script = load_script(ROOT / "eval" / "track.py", "track_script")
perturb_script = load_script(ROOT / "eval" / "perturb.py", "perturb_script")
Q0 = protocol.start_posture()


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    trainer = Trainer(BabbleConfig(movements=3000, eval_points=1))
    trainer.run()
    path = tmp_path_factory.mktemp("model") / "checkpoint.pt"
    save_checkpoint(path, trainer, metrics=trainer.summary())
    return trainer.finger, trainer.net.finger(0).requires_grad_(False), path


def near_start(plant, n=12, fixed=None, seed=3):
    g = torch.Generator().manual_seed(seed)
    q = Q0 + (2 * torch.rand(n, 4, generator=g, dtype=torch.float64) - 1) * 0.3
    if fixed is not None:
        q[:, fixed] = Q0[fixed]
    return plant.fk(plant.clamp(q))


def test_no_perturbation_is_the_plain_loop_bit_for_bit(trained):
    finger, net, _ = trained
    targets = protocol.targets(finger.fk(Q0))
    plain = reach(finger, DirectController(net), targets)
    empty = reach(finger, DirectController(net), targets, perturbations=[])
    torch.testing.assert_close(empty.q, plain.q, rtol=0, atol=0)


@pytest.mark.parametrize("joint", [0, 2, 3])
def test_a_clamped_joint_never_moves_and_the_others_still_reach(trained, joint):
    finger, net, _ = trained
    name = finger.joint_names[joint]
    targets = near_start(finger, fixed=joint)
    for ctrl in (DirectController(net), PinvController(finger)):
        res = reach(finger, ctrl, targets, Q0, perturbations=[P.Clamp(name)])
        assert bool((res.q[..., joint] == Q0[joint]).all())
        assert float(res.error_mm.mean()) <= 0.02 and int(res.reached.sum()) >= 11


def test_clamp_at_an_angle_starts_there(trained):
    finger, net, _ = trained
    res = reach(finger, PinvController(finger), finger.fk(Q0)[None], Q0, perturbations=[P.Clamp("rh_FFJ1", 45.0)])
    assert bool((res.q[..., 3] == math.radians(45.0)).all())


def test_a_jam_locks_the_joint_from_its_time_on(trained):
    finger, net, _ = trained
    res = reach(finger, DirectController(net), protocol.targets(finger.fk(Q0))[:4], Q0,
                perturbations=[P.Jam("rh_FFJ3", 0.2)])
    k = round(0.2 / 0.005)
    assert not bool((res.q[: k - 1, :, 1] == res.q[0, :, 1]).all())  # it moved before
    assert bool((res.q[k + 1:, :, 1] == res.q[k + 1, :, 1]).all())  # and not after


def test_a_push_displaces_the_joint_and_the_reach_recovers(trained):
    finger, net, _ = trained
    target = protocol.targets(finger.fk(Q0))[:3]
    calm = reach(finger, DirectController(net), target, Q0)
    pushed = reach(finger, DirectController(net), target, Q0, perturbations=[P.Push("rh_FFJ2", 0.15, 0.2)])
    k = round(0.2 / 0.005)
    jump = pushed.q[k + 1, :, 2] - pushed.q[k, :, 2]
    assert bool((jump > 0.1).all())
    assert bool(pushed.reached.all()) and float(pushed.peak_joint_speed.max()) > float(calm.peak_joint_speed.max())


def test_a_tool_moves_the_tip_point_in_the_tip_frame(trained):
    finger, net, _ = trained
    tool = P.Tool([0.0, 0.0, 0.025]).modify_plant(finger)
    g = torch.Generator().manual_seed(0)
    q = finger.lower + torch.rand(20, 4, generator=g, dtype=torch.float64) * (finger.upper - finger.lower)
    # the Shadow finger's distal link points along its flexion chain: 25 mm more on the last segment
    q4, q3, q2, q1 = q.unbind(-1)
    a = q3 + q2 + q1
    extra = torch.stack([-torch.sin(q4) * 0.025 * torch.cos(a), -0.025 * torch.sin(a),
                         torch.cos(q4) * 0.025 * torch.cos(a)], -1)
    torch.testing.assert_close(tool.fk(q), shadow_closed_form(q) + extra, rtol=0, atol=1e-12)
    torch.testing.assert_close(finger.fk(q), shadow_closed_form(q), rtol=0, atol=1e-12)  # the original is untouched
    res = reach(finger, DirectController(net), near_start(tool), Q0, perturbations=[P.Tool([0, 0, 0.025])])
    assert float(res.error_mm.mean()) <= 0.02 and int(res.reached.sum()) >= 11


def test_growth_scales_every_phalanx(trained):
    finger, _, _ = trained
    grown = P.Growth(1.1).modify_plant(finger)
    q = torch.tensor([[0.1, 0.3, 0.5, 0.2]], dtype=torch.float64)
    q4, q3, q2, q1 = q.unbind(-1)
    r_par = 1.1 * (0.045 * torch.cos(q3) + 0.025 * torch.cos(q3 + q2) + 0.026 * torch.cos(q3 + q2 + q1))
    r_perp = 1.1 * (0.045 * torch.sin(q3) + 0.025 * torch.sin(q3 + q2) + 0.026 * torch.sin(q3 + q2 + q1))
    expected = torch.stack([0.033 - torch.sin(q4) * r_par, -r_perp, 0.095 + torch.cos(q4) * r_par], -1)
    torch.testing.assert_close(grown.fk(q), expected, rtol=0, atol=1e-12)


def test_delayed_vision_with_the_efference_copy_is_calm_and_without_it_is_not(trained):
    finger, net, _ = trained
    targets = protocol.targets(finger.fk(Q0))[::3]
    calm = reach(finger, DirectController(net), targets, Q0)
    late = reach(finger, DirectController(net), targets, Q0, perturbations=[P.Delay(100)])
    assert bool(late.reached.all())
    assert float(late.peak_joint_speed.max()) <= 1.5 * float(calm.peak_joint_speed.max())
    plain = reach(finger, DirectController(net), targets, Q0, perturbations=[P.Delay(100, efference=False)])
    assert float(plain.error_mm.mean()) > 1.0  # the plain loop oscillates at g0·delay > π/2


def test_noisy_vision_is_filtered_and_seeded(trained):
    finger, net, _ = trained
    targets = protocol.targets(finger.fk(Q0))[::2]
    fused = reach(finger, DirectController(net), targets, Q0, perturbations=[P.Noise(0.5, seed=4)])
    again = reach(finger, DirectController(net), targets, Q0, perturbations=[P.Noise(0.5, seed=4)])
    other = reach(finger, DirectController(net), targets, Q0, perturbations=[P.Noise(0.5, seed=5)])
    raw = reach(finger, DirectController(net), targets, Q0, perturbations=[P.Noise(0.5, seed=4, efference=False)])
    assert float(fused.error_mm.mean()) <= 0.1 < float(raw.error_mm.mean())
    torch.testing.assert_close(fused.q, again.q, rtol=0, atol=0)
    assert not torch.equal(fused.final_q, other.final_q)


def test_rotated_vision_still_reaches_along_a_curved_path(trained):
    finger, net, _ = trained
    from cortex_ik import metrics

    targets = protocol.targets(finger.fk(Q0))[:8]
    straight = reach(finger, DirectController(net), targets, Q0)
    turned = reach(finger, DirectController(net), targets, Q0, perturbations=[P.Rotate(20)])
    assert bool(turned.reached.all())
    bend = metrics.summarise_batch(turned.t.numpy(), turned.x.numpy())["max_deviation_pct_mean"]
    assert bend > 2 * metrics.summarise_batch(straight.t.numpy(), straight.x.numpy())["max_deviation_pct_mean"]


def test_a_target_jump_ends_at_the_new_target(trained):
    finger, net, _ = trained
    p0 = finger.fk(Q0)
    first = protocol.targets(p0)[:4]
    second = 2 * p0 - first
    res = reach(finger, DirectController(net), first, Q0, perturbations=[P.TargetJump(second, 0.2)])
    assert float((res.final_x - second).norm(dim=-1).max()) * 1000 < 0.1
    torch.testing.assert_close(res.target, second)


def test_directik_movement_mode_takes_perturbations(trained):
    finger, net, _ = trained
    layer = DirectIK(finger, net, mode="movement", perturbations=[P.Clamp("rh_FFJ4")])
    q = layer(near_start(finger, 3, fixed=0))
    assert bool((q[:, 0] == Q0[0]).all())


# A perturbation is just a class: these three are defined here, and the loop runs them through its hooks alone.
class VisionOffset(P.Perturbation):
    """Vision sees every fingertip sample shifted by a constant ``offset`` (3,), metres (a miscalibrated camera)."""

    def __init__(self, offset):
        self.offset = torch.as_tensor(offset, dtype=torch.float64)

    def observe(self, state, x):
        return x + self.offset.to(x)


class SensedGain(P.Perturbation):
    """The seen difference vector scaled by ``gain`` (vision that misjudges distances)."""

    def __init__(self, gain):
        self.gain = gain

    def difference(self, state, error):
        return self.gain * error


class Ceiling(P.Perturbation):
    """Joint ``j`` may not rise above ``rad`` (a soft-tissue stop below the URDF limit)."""

    def __init__(self, j, rad):
        self.j, self.rad = j, rad

    def bounds(self, state):
        upper = state.upper.clone()
        upper[..., self.j] = torch.clamp(upper[..., self.j], max=self.rad)
        return state.lower, upper


class LateEye(P.Perturbation):
    """Vision 100 ms late, declared through the sensing hook only (the loop's Vision realises and filters it)."""

    def sensing(self):
        return P.Sensing(latency_s=0.1)


def test_a_perturbation_with_every_hook_left_alone_is_the_plain_loop_bit_for_bit(trained):
    finger, net, _ = trained
    targets = protocol.targets(finger.fk(Q0))[:6]
    plain = reach(finger, DirectController(net), targets, Q0)
    hooked = reach(finger, DirectController(net), targets, Q0, perturbations=[P.Perturbation()])
    torch.testing.assert_close(hooked.q, plain.q, rtol=0, atol=0)


def test_a_new_vision_offset_is_reached_in_what_vision_sees(trained):
    finger, net, _ = trained
    targets = protocol.targets(finger.fk(Q0))[:6]
    offset = torch.tensor([0.0, 0.002, -0.001], dtype=torch.float64)
    for ctrl in (DirectController(net), PinvController(finger)):
        res = reach(finger, ctrl, targets, Q0, perturbations=[VisionOffset(offset)])
        # the seen fingertip, x + offset, lands on the target: the true one stops `offset` short of it
        torch.testing.assert_close(res.final_x, targets - offset, rtol=0, atol=2e-6)


def test_a_new_difference_and_a_new_joint_bound_take_part_without_a_loop_change(trained):
    finger, net, _ = trained
    targets = protocol.targets(finger.fk(Q0))[:6]
    plain = reach(finger, DirectController(net), targets, Q0)
    slow = reach(finger, DirectController(net), targets, Q0, perturbations=[SensedGain(0.5)])
    assert bool(slow.reached.all()) and int(slow.steps.min()) > int(plain.steps.max())  # half the gain: slower
    ceiling = float(Q0[2]) + 0.05
    free = reach(finger, PinvController(finger), targets, Q0)
    capped = reach(finger, PinvController(finger), targets, Q0, perturbations=[Ceiling(2, ceiling)])
    assert float(free.q[..., 2].max()) > ceiling  # the stop binds
    assert float(capped.q[..., 2].max()) <= ceiling


def test_a_declared_latency_is_the_delay_bit_for_bit(trained):
    finger, net, _ = trained
    targets = protocol.targets(finger.fk(Q0))[::4]
    late = reach(finger, DirectController(net), targets, Q0, perturbations=[LateEye()])
    delay = reach(finger, DirectController(net), targets, Q0, perturbations=[P.Delay(100)])
    torch.testing.assert_close(late.q, delay.q, rtol=0, atol=0)


def test_go_signal_beta_zero_is_a_step():
    assert go_signal(0.0, g0=200.0, beta=0.0) == 200.0
    torch.testing.assert_close(go_signal(torch.tensor([0.0, 0.1]), g0=5.0, beta=0.0), torch.tensor([5.0, 5.0]))
    ReachSettings(beta=0.0)  # allowed: the tracking loop's
    with pytest.raises(ValueError, match="beta: expected a finite non-negative number"):
        ReachSettings(beta=-1.0)


@pytest.mark.parametrize(
    "make, fragment",
    [
        (lambda f: P.Clamp("rh_FFJ9").check(f), "clamp: 'rh_FFJ9' is not an actuated joint"),
        (lambda f: P.Clamp("rh_FFJ3", 120).check(f), "clamp: rh_FFJ3 = 120° is outside its limits"),
        (lambda f: P.Tool([0, 0]), "tool: expected an offset of 3 finite numbers"),
        (lambda f: P.Tool([0, 0, float("nan")]), "tool: expected an offset of 3 finite numbers"),
        (lambda f: P.Delay(-1), "delay: expected a finite non-negative number"),
        (lambda f: P.Noise(float("inf")), "noise: expected a finite non-negative number"),
        (lambda f: P.Rotate(float("nan")), "rotate: expected a value in (-inf, inf), got nan"),
        (lambda f: P.Clamp("rh_FFJ3", float("inf")), "clamp: expected a value in (-inf, inf), got inf"),
        (lambda f: P.Push("rh_FFJ3", True), "push: expected a value in (-inf, inf), got True"),
        (lambda f: P.Noise(0.1, seed=-1), "seed: expected an integer >= 0, got -1"),
        (lambda f: P.TargetSchedule(torch.zeros(0, 3)), "targets: expected a schedule of shape (K, ..., 3)"),
        (lambda f: P.Tool([0, 0, 0.01], tip="rh_mftip").modify_plant(f), "tool: tip 'rh_mftip' is not this finger's"),
    ],
)
def test_bad_perturbations_are_value_errors_naming_them(trained, make, fragment):
    finger, _, _ = trained
    with pytest.raises(ValueError) as info:
        make(finger)
    assert fragment in str(info.value)


# ---------------------------------------------------------------------------------------------------- command line
@pytest.mark.parametrize(
    "options, fragment",
    [
        (["--clamp", "rh_FFJ9"], "'rh_FFJ9' is not an actuated joint"),
        (["--clamp", "rh_FFJ3=200"], "is outside its limits"),
        (["--clamp", "rh_FFJ3=abc"], "--clamp: expected JOINT or JOINT=DEG"),
        (["--tool", "0,0"], "--tool: expected [TIP:]DX,DY,DZ"),
        (["--delay", "-5"], "--delay: expected a finite non-negative number"),
        (["--noise", "nan"], "--noise: expected a finite non-negative number"),
        (["--rotate", "inf"], "--rotate: expected a finite number"),
    ],
)
def test_reach_script_refuses_bad_perturbations(trained, tmp_path, capsys, options, fragment):
    _, _, path = trained
    (tmp_path / "t.csv").write_text("x,y,z\n0.033,-0.05,0.14\n")
    out = tmp_path / "o.csv"
    assert reach_script.cli(["--checkpoint", str(path), "--targets", str(tmp_path / "t.csv"), "--out", str(out),
                             *options]) == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err and len(err.splitlines()) == 1 and not out.exists()


def test_reach_script_with_a_clamp_and_a_tool(trained, tmp_path):
    finger, _, path = trained
    tool = P.Tool([0, 0, 0.025]).modify_plant(finger)
    targets = near_start(tool, 4, fixed=0)
    (tmp_path / "t.csv").write_text("x,y,z\n" + "\n".join(",".join(map(repr, t.tolist())) for t in targets) + "\n")
    out = tmp_path / "o.csv"
    assert reach_script.cli(["--checkpoint", str(path), "--targets", str(tmp_path / "t.csv"), "--out", str(out),
                             "--clamp", "rh_FFJ4", "--tool", "0,0,0.025"]) == 0
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    for row, t in zip(rows, targets, strict=True):
        assert float(row["rh_FFJ4"]) == float(Q0[0])
        tip = torch.tensor([float(row[c]) for c in ("tip_x", "tip_y", "tip_z")], dtype=torch.float64)
        assert float((tip - t).norm()) * 1000 == pytest.approx(float(row["error_mm"]), rel=1e-9)  # the tool's end
        assert row["reached"] == "true"


def test_a_hand_clamp_and_a_tool_on_a_named_tip(tmp_path):
    trainer = Trainer(BabbleConfig(urdf=str(DATA / "toy_hand.urdf"), tips=("a_tip", "b_tip"), movements=1500,
                                   eval_points=1, n_basis=16))
    trainer.run()
    path = tmp_path / "hand.pt"
    save_checkpoint(path, trainer)
    hand, ev = trainer.hand, trainer.evaluator
    rows = ["tip,x,y,z", "b_tip," + ",".join(map(repr, ev.targets[3, 1].tolist()))]
    (tmp_path / "t.csv").write_text("\n".join(rows) + "\n")
    out = tmp_path / "o.csv"
    assert reach_script.cli(["--checkpoint", str(path), "--targets", str(tmp_path / "t.csv"), "--out", str(out),
                             "--clamp", "1", "--tool", "a_tip:0,0,0.01"]) == 0
    with out.open() as fh:
        row = next(csv.DictReader(fh))
    assert float(row["1"]) == float(hand.pack(ev.q0)[3])  # joint "1" of finger b stayed locked
    assert reach_script.cli(["--checkpoint", str(path), "--targets", str(tmp_path / "t.csv"), "--out", str(out),
                             "--tool", "0,0,0.01"]) == 2  # a hand needs the tip named


# -------------------------------------------------------------------------------------------------------- tracking
@pytest.mark.parametrize("frequency, goal_mm", [(0.5, 0.01), (2.0, 0.1)])
def test_a_circle_is_tracked_within_the_goal(trained, frequency, goal_mm):
    finger, net, _ = trained
    t, path = shape_path("circle", finger.fk(Q0), size_m=0.010, frequency_hz=frequency)
    res = track(finger, DirectController(net), t, path, Q0)
    assert float(res.rms_mm()) <= goal_mm
    speed = (res.q[1:] - res.q[:-1]).abs().amax() / 0.005
    assert float(speed) < 3.0  # human-like joint speeds, no bursts


@pytest.mark.parametrize("shape", ["eight", "triangle"])
def test_other_shapes_start_at_the_start_fingertip(trained, shape):
    finger, net, _ = trained
    p0 = finger.fk(Q0)
    t, path = shape_path(shape, p0, frequency_hz=1.0)
    torch.testing.assert_close(path[0], p0)
    assert float(track(finger, DirectController(net), t, path, Q0).rms_mm()) < 0.05


def test_a_batch_of_paths_is_tracked_as_each_path_alone(trained):
    finger, net, _ = trained
    p0 = finger.fk(Q0)
    t, _ = shape_path("circle", p0, frequency_hz=1.0)
    paths = torch.stack([shape_path(s, p0, frequency_hz=1.0)[1] for s in ("circle", "eight", "triangle")], 1)
    batched = track(finger, DirectController(net), t, paths, Q0)  # (T, 3, 3) paths
    assert batched.q.shape == (t.numel(), 3, 4) and batched.rms_mm().shape == (3,)
    for b in range(3):
        alone = track(finger, DirectController(net), t, paths[:, b], Q0)
        torch.testing.assert_close(batched.q[:, b], alone.q, rtol=0, atol=1e-12)
        torch.testing.assert_close(batched.error_mm[:, b], alone.error_mm, rtol=0, atol=1e-9)


def test_tracking_takes_the_perturbations_of_a_reach(trained):
    finger, net, _ = trained
    t, path = shape_path("circle", finger.fk(Q0), size_m=0.010, frequency_hz=0.5)
    clamped = track(finger, DirectController(net), t, path, Q0, perturbations=[P.Clamp("rh_FFJ4")])
    assert bool((clamped.q[..., 0] == Q0[0]).all()) and float(clamped.rms_mm()) <= 0.02  # the path is in y-z
    tool = P.Tool([0.0, 0.0, 0.02])
    t, path = shape_path("circle", tool.modify_plant(finger).fk(Q0), size_m=0.010, frequency_hz=0.5)
    held = track(finger, DirectController(net), t, path, Q0, perturbations=[tool])
    assert float(held.rms_mm()) <= 0.05  # the tool's end follows the path
    torch.testing.assert_close(held.x, tool.modify_plant(finger).fk(held.q), rtol=0, atol=1e-12)
    late = track(finger, DirectController(net), t, path, Q0, perturbations=[tool, P.Delay(50)])
    assert bool(torch.isfinite(late.error_mm).all()) and float(late.rms_mm()) > float(held.rms_mm())


def test_path_validation():
    with pytest.raises(ValueError, match="t: expected strictly increasing times"):
        check_path(torch.tensor([0.0, 0.2, 0.1]), torch.zeros(3, 3))
    with pytest.raises(ValueError, match="at least 2 path samples"):
        check_path(torch.tensor([0.0]), torch.zeros(1, 3))
    with pytest.raises(ValueError, match="shape: expected one of"):
        shape_path("square", torch.zeros(3))


def test_track_script_writes_one_row_per_sample_and_refuses_bad_paths(trained, tmp_path, capsys):
    finger, _, path = trained
    out = tmp_path / "o.csv"
    p0 = finger.fk(Q0).tolist()
    rows = ["t,x,y,z"] + [f"{k * 0.05!r},{p0[0]!r},{p0[1] + 0.0002 * k!r},{p0[2]!r}" for k in range(21)]
    (tmp_path / "p.csv").write_text("\n".join(rows) + "\n")
    assert track_script.cli(["--checkpoint", str(path), "--path", str(tmp_path / "p.csv"), "--out", str(out)]) == 0
    with out.open() as fh:
        reader = csv.DictReader(fh)
        table = list(reader)
    assert reader.fieldnames == ["t", "x", "y", "z", *finger.joint_names, "tip_x", "tip_y", "tip_z", "error_mm"]
    assert len(table) == 21 and max(float(r["error_mm"]) for r in table) < 0.05
    (tmp_path / "bad.csv").write_text("t,x,y,z\n0,0,0,0\n0,0,0,0\n")
    assert track_script.cli(["--checkpoint", str(path), "--path", str(tmp_path / "bad.csv"), "--out",
                             str(tmp_path / "b.csv")]) == 2
    assert "strictly increasing" in capsys.readouterr().err and not (tmp_path / "b.csv").exists()
    (tmp_path / "not.csv").write_text("x,y,z\n0,0,0\n")
    assert track_script.cli(["--checkpoint", str(path), "--path", str(tmp_path / "not.csv"), "--out",
                             str(tmp_path / "b.csv")]) == 2
    assert "lacks column(s) t" in capsys.readouterr().err
    for controller in ("forward", "corrected"):  # the forward model of a command plant's commands
        assert track_script.cli(["--checkpoint", str(path), "--path", str(tmp_path / "p.csv"), "--out",
                                 str(tmp_path / "c.csv"), "--controller", controller]) == 2
        assert "needs a checkpoint trained on a command plant" in capsys.readouterr().err


def test_track_script_takes_the_perturbation_options(trained, tmp_path, capsys):
    finger, _, path = trained
    out = tmp_path / "o.csv"
    assert track_script.cli(["--checkpoint", str(path), "--shape", "circle", "--duration", "1", "--out", str(out),
                             "--clamp", "rh_FFJ4", "--tool", "0,0,0.02", "--delay", "20"]) == 0
    with out.open() as fh:
        table = list(csv.DictReader(fh))
    assert {float(r["rh_FFJ4"]) for r in table} == {float(Q0[0])}
    q = torch.tensor([[float(r[n]) for n in finger.joint_names] for r in table], dtype=torch.float64)
    tip = torch.tensor([[float(r[c]) for c in ("tip_x", "tip_y", "tip_z")] for r in table], dtype=torch.float64)
    torch.testing.assert_close(tip, P.Tool([0, 0, 0.02]).modify_plant(finger).fk(q), rtol=0, atol=1e-9)
    start = torch.tensor([float(table[0][c]) for c in ("x", "y", "z")], dtype=torch.float64)
    torch.testing.assert_close(start, tip[0], rtol=0, atol=1e-12)  # the shape starts at the tool's end
    assert track_script.cli(["--checkpoint", str(path), "--shape", "circle", "--out", str(tmp_path / "b.csv"),
                             "--rotate", "nan"]) == 2
    assert "--rotate: expected a finite number" in capsys.readouterr().err and not (tmp_path / "b.csv").exists()


def test_the_perturbation_suite_writes_its_table(trained, tmp_path):
    _, _, path = trained
    res = perturb_script.run(path, tmp_path)
    names = {r["condition"] for r in res["rows"]}
    assert {"unperturbed", "tool 25 mm", "delay 100 ms", "noise 0.5 mm", "rotation 20°", "target jump at 200 ms",
            "growth +10 %"} <= names
    assert {r["controller"] for r in res["rows"]} == {"direct", "pinv", "dls"}
    assert len(res["growth"]) == 2 and all(g["open_loop_after_mm"] < g["open_loop_before_mm"] for g in res["growth"])
    text = (tmp_path / "perturbations.md").read_text()
    assert "| delay 100 ms | direct |" in text
    assert (tmp_path / "perturbations.png").stat().st_size > 10_000 and (tmp_path / "perturb.json").is_file()


def test_a_clamp_on_one_finger_of_a_hand_leaves_the_other_fingers_reaches_alone():
    """A hand's padding slots (lower = upper = 0) are not locked joints: clamping FFJ4 changes FF's reach only."""
    from cortex_ik.hand import Hand

    hand = Hand(dtype=torch.float64)  # the Shadow hand: FF, MF, RF have 4 joints in 5 slots
    gen = torch.Generator().manual_seed(4)
    net = babble(hand, n_basis=16, cycles=10, ridge=1e-3, generator=gen)
    start = hand.clamp((hand.lower + hand.upper) / 2)
    q = hand.clamp(start + (2 * torch.rand(6, *start.shape, generator=gen, dtype=torch.float64) - 1) * 0.2)
    targets = hand.fk(q * hand.joint_mask)
    controller = DirectController(net.requires_grad_(False))
    plain = reach(hand, controller, targets, start, submovements=0)  # a perturbed reach is one movement
    clamped = reach(hand, controller, targets, start, perturbations=[P.Clamp("rh_FFJ4")])
    ff = hand.tips.index("rh_fftip")
    others = [f for f in range(hand.n_fingers) if f != ff]
    torch.testing.assert_close(clamped.q[..., others, :], plain.q[..., others, :], rtol=0, atol=1e-12)
    assert bool((clamped.q[..., ff, 0] == start[ff, 0]).all())
