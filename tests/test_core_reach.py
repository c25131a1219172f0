"""GO-gated reaching: baselines reach the protocol, the loop's outputs, unreachable targets."""

from __future__ import annotations

import pytest
import torch

from cortex_ik import protocol
from cortex_ik.reach import DLSController, PinvController, ReachSettings, go_signal, reach


@pytest.fixture(scope="module")
def targets(finger64):
    return protocol.targets(finger64.fk(protocol.start_posture()))


def test_pinv_reaches_all_18_targets(finger64, targets):
    res = reach(finger64, PinvController(finger64), targets)
    assert res.error_mm.max() < 0.002
    assert bool(res.reached.all())
    assert res.q.shape == (len(res.t), 18, 4) and res.x.shape == (len(res.t), 18, 3)
    torch.testing.assert_close(res.x[-1], finger64.fk(res.q[-1]))
    duration = float(res.t[res.steps.max()])
    assert 0.4 <= duration <= 1.5  # human-like movement time, simulated seconds


def test_dls_reaches_and_open_loop_pinv_is_close(finger64, targets):
    assert reach(finger64, DLSController(finger64), targets).error_mm.max() < 0.01
    # Open loop with the exact inverse only suffers the Euler discretisation of the path.
    assert reach(finger64, PinvController(finger64), targets, open_loop=True).error_mm.max() < 0.05


def test_go_signal_rises_from_zero():
    t = torch.linspace(0, 2, 50)
    g = go_signal(t, g0=10.0, beta=0.1)
    assert g[0] == 0 and bool((g[1:] > g[:-1]).all()) and float(g[-1]) < 10.0


def test_speed_profile_is_single_peaked(finger64, targets):
    res = reach(finger64, PinvController(finger64), targets[:1])
    speed = (res.x[1:, 0] - res.x[:-1, 0]).norm(dim=-1)
    k = int(speed.argmax())
    assert 0 < k < len(speed) - 1
    assert bool((speed[1 : k + 1] >= speed[:k]).all()) and bool((speed[k + 1 :] <= speed[k:-1] + 1e-12).all())


def test_unreachable_target_is_finite_and_not_reached(finger64):
    res = reach(finger64, DLSController(finger64), torch.tensor([[0.033, 0.0, 0.30]], dtype=torch.float64))
    assert not bool(res.reached[0])
    assert bool(torch.isfinite(res.q).all()) and bool(torch.isfinite(res.error_mm).all())
    assert bool((res.final_q >= finger64.lower).all() and (res.final_q <= finger64.upper).all())


def test_batched_equals_one_at_a_time(finger64, targets):
    both = reach(finger64, PinvController(finger64), targets[:3])
    for b in range(3):
        one = reach(finger64, PinvController(finger64), targets[b])
        torch.testing.assert_close(one.final_q[0], both.final_q[b])


def test_bad_inputs(finger64):
    ctrl = PinvController(finger64)
    with pytest.raises(ValueError, match="target: expected finite values"):
        reach(finger64, ctrl, torch.tensor([float("nan"), 0.0, 0.1]))
    with pytest.raises(ValueError, match=r"target: expected shape \(\.\.\., 3\)"):
        reach(finger64, ctrl, torch.zeros(2, 2))
    with pytest.raises(ValueError, match="q0"):
        reach(finger64, ctrl, torch.zeros(3), q0=torch.zeros(3))
    with pytest.raises(ValueError, match="dt"):
        reach(finger64, ctrl, torch.zeros(3), dt=0.0)


@pytest.fixture(scope="module")
def trained(finger64):
    from cortex_ik.training import BabbleConfig, Trainer

    trainer = Trainer(BabbleConfig(movements=4000, eval_points=1, seed=0))
    trainer.run()
    return trainer.net.finger(0)


def test_learned_map_stretches_fully_and_calmly_into_the_singular_region(finger64, trained):
    """Fig. 4A: beyond reach, the learned map ends at the outstretched tip at ≤ 1/3 of J⁺'s peak joint speed."""
    from cortex_ik.reach import DirectController

    targets = protocol.singular_targets()
    best = finger64.fk(torch.zeros(4, dtype=torch.float64))  # the outstretched tip: nearest reachable point
    with torch.no_grad():
        direct = reach(finger64, DirectController(trained), targets)
        pinv = reach(finger64, PinvController(finger64), targets)
        plain = reach(finger64, DirectController(trained), targets, limit_aware=False)
    for k in (1, 2):  # 1 and 2 mm beyond reach
        assert float((direct.final_x[k] - best).norm()) * 1e3 <= 0.5
        assert float(direct.peak_joint_speed[k]) <= float(pinv.peak_joint_speed[k]) / 3
    assert float((plain.final_x[2] - best).norm()) * 1e3 > 1.0  # without limit awareness it stalls short


def test_reach_errors_is_both_reaches():
    """Closed and open loop side by side in one batch give the two separate reaches (Shadow hand, a net whose
    reaches meet the limits, so the limit-aware plan runs too; uneven settling times), to the batched kernels'
    rounding."""
    from conftest import babble
    from cortex_ik.hand import Hand
    from cortex_ik.reach import DirectController, reach_errors

    hand = Hand(dtype=torch.float64)
    ctrl = DirectController(babble(hand, n_basis=16, cycles=6))
    q0 = protocol.default_start(hand)
    g = torch.Generator().manual_seed(3)
    u = torch.rand(7, *q0.shape, generator=g, dtype=torch.float64)
    target = hand.fk(hand.lower + u * (hand.upper - hand.lower))  # (7, F, 3)
    closed, open_ = reach_errors(hand, ctrl, target, q0)
    alone = reach(hand, ctrl, target, q0, submovements=0)  # an evaluation is one movement
    same = {"rtol": 0, "atol": 1e-9}  # mm
    torch.testing.assert_close(closed, alone.error_mm.detach(), **same)
    torch.testing.assert_close(open_, reach(hand, ctrl, target, q0, open_loop=True).error_mm.detach(), **same)
    assert float(open_.min()) > 1e-3  # the open loop is not the closed loop's answer
    assert int(alone.steps.min()) < int(alone.steps.max())  # the fingers settled at different times
    single = reach_errors(hand, ctrl, target[0], q0)  # an unbatched target: B = 1, as reach gives
    torch.testing.assert_close(single[0], reach(hand, ctrl, target[0], q0, submovements=0).error_mm.detach(), **same)
    # re-planning around the limits with the exact Jacobian, whose re-plans are faster than its plain plan: the
    # closed-loop items of the batch are not slowed to the plain plan's speed either (keep_speed is off)
    replan = ReachSettings(limit_method="replan")
    pinv = PinvController(hand)
    closed, open_ = reach_errors(hand, pinv, target, q0, settings=replan)
    torch.testing.assert_close(closed, reach(hand, pinv, target, q0, settings=replan, submovements=0).error_mm, **same)
    torch.testing.assert_close(open_, reach(hand, pinv, target, q0, settings=replan, open_loop=True).error_mm, **same)


def test_reach_errors_rejects_bad_input(finger64, targets):
    from cortex_ik.reach import reach_errors

    with pytest.raises(ValueError, match="^controller: expected a callable"):
        reach_errors(finger64, "pinv", targets)
    with pytest.raises(ValueError, match="^target: "):
        reach_errors(finger64, PinvController(finger64), targets[..., :2])
    nan = lambda q: torch.full((*q.shape, 3), float("nan"), dtype=q.dtype)  # noqa: E731
    with pytest.raises(ValueError, match="NaN/inf"):
        reach_errors(finger64, nan, targets)


# --- Corrective submovements -------------------------------------------------------------------------------------

#: A start (rad) from which the pseudoinverse loop stops 0.06 mm short of its first posture target, against a limit.
STALLING_START = [-0.2174, 0.0361, 0.7777, 0.2425]


def _stalling(finger64):
    q0 = torch.tensor(STALLING_START, dtype=torch.float64)
    return q0, protocol.posture_targets(finger64, q0)


def test_a_corrective_submovement_reaches_what_the_movement_stopped_short_of(finger64):
    q0, targets = _stalling(finger64)
    ctrl = PinvController(finger64)
    plain = reach(finger64, ctrl, targets, q0, tol_mm=0.01, submovements=0)
    fixed = reach(finger64, ctrl, targets, q0, tol_mm=0.01, submovements=2)
    missed = plain.error_mm > 0.01
    assert bool(missed.any()), "the start no longer makes the loop stop short: pick another"
    assert float(fixed.error_mm.max()) <= 0.01
    assert fixed.submovements.tolist() == missed.to(torch.long).tolist()  # one each: the first was enough
    # Fingers that reached hold still, bit for bit; the trajectory goes on through the submovement.
    assert torch.equal(fixed.final_q[~missed], plain.final_q[~missed])
    assert torch.equal(fixed.q[: len(plain.t)], plain.q)
    assert len(fixed.t) > len(plain.t) and fixed.q.shape[1:] == plain.q.shape[1:]
    assert bool((fixed.q >= finger64.lower).all() and (fixed.q <= finger64.upper).all())
    torch.testing.assert_close(fixed.x, finger64.fk(fixed.q.reshape(-1, 4)).reshape(fixed.x.shape))
    assert bool((fixed.steps[missed] > plain.steps[missed]).all())
    assert bool((fixed.peak_joint_speed >= plain.peak_joint_speed).all())
    # The joint-space move is GO-gated: it starts and ends at rest.
    speed = (fixed.q[1:, missed] - fixed.q[:-1, missed]).norm(dim=-1)[len(plain.t) - 1:]
    assert float(speed[0]) < 0.05 * float(speed.max())


def test_no_submovement_is_made_when_every_finger_reached(finger64, targets):
    plain = reach(finger64, PinvController(finger64), targets, submovements=0)
    again = reach(finger64, PinvController(finger64), targets, submovements=3)
    assert torch.equal(plain.q, again.q) and torch.equal(plain.error_mm, again.error_mm)
    assert int(again.submovements.sum()) == 0 and int(plain.submovements.sum()) == 0


def test_a_closed_loop_reach_makes_submovements_by_default(finger64):
    """reach's default (submovements=None) is DEFAULT_SUBMOVEMENTS in a closed loop without perturbations, and one
    movement otherwise, where submovements cannot be made (no refusal then)."""
    from cortex_ik.perturb import Noise
    from cortex_ik.reach import DEFAULT_SUBMOVEMENTS

    assert DEFAULT_SUBMOVEMENTS >= 1
    q0, targets = _stalling(finger64)
    ctrl = PinvController(finger64)
    default = reach(finger64, ctrl, targets, q0, tol_mm=0.01)
    spelled = reach(finger64, ctrl, targets, q0, tol_mm=0.01, submovements=DEFAULT_SUBMOVEMENTS)
    one = reach(finger64, ctrl, targets, q0, tol_mm=0.01, submovements=0)
    assert torch.equal(default.q, spelled.q) and torch.equal(default.submovements, spelled.submovements)
    assert int(default.submovements.sum()) >= 1 and float(default.error_mm.max()) <= 0.01
    assert float(one.error_mm.max()) > 0.01
    for kwargs in ({"open_loop": True}, {"perturbations": [Noise(0.0, seed=0)]}):
        assert torch.equal(reach(finger64, ctrl, targets, q0, **kwargs).q,
                           reach(finger64, ctrl, targets, q0, submovements=0, **kwargs).q)


def test_submovements_on_a_hand_move_only_the_fingers_that_missed():
    from cortex_ik.hand import SHADOW_HAND_URDF, Hand

    hand = Hand(SHADOW_HAND_URDF, dtype=torch.float64)
    gen = torch.Generator().manual_seed(0)
    torch.rand(hand.lower.shape, generator=gen, dtype=torch.float64)
    start = hand.clamp(hand.lower + torch.rand(hand.lower.shape, generator=gen, dtype=torch.float64)
                       * (hand.upper - hand.lower))  # eval/starts.py's "random 1", where the thumb stops short
    targets = torch.stack([protocol.posture_targets(f, start[i, : f.n_joints]) for i, f in enumerate(hand.fingers)],
                          dim=1)  # (18, F, 3)
    ctrl = PinvController(hand)
    plain = reach(hand, ctrl, targets, start, tol_mm=0.01, submovements=0)
    fixed = reach(hand, ctrl, targets, start, tol_mm=0.01, submovements=2)
    missed = plain.error_mm > 0.01
    assert bool(missed.any()) and bool((~missed[missed.any(-1)]).any()), "no item with a hit beside a miss"
    assert int((fixed.error_mm > 0.01).sum()) < int(missed.sum())
    moved = fixed.submovements > 0
    assert bool(moved[missed].all()) and not bool(moved[~missed].any())
    assert torch.equal(fixed.final_q[~missed], plain.final_q[~missed])


@pytest.mark.parametrize("bad, message", [(-1, "expected an integer >= 0"), (True, "expected an integer >= 0"),
                                          (1.5, "expected an integer >= 0")])
def test_bad_submovements_are_one_line_errors(finger64, targets, bad, message):
    with pytest.raises(ValueError, match=f"submovements: {message}"):
        reach(finger64, PinvController(finger64), targets, submovements=bad)


def test_submovements_need_a_closed_loop_without_perturbations(finger64, targets):
    from cortex_ik.perturb import Clamp

    with pytest.raises(ValueError, match="submovements: expected 0 here .an open-loop reach"):
        reach(finger64, PinvController(finger64), targets, open_loop=True, submovements=1)
    with pytest.raises(ValueError, match="submovements: expected 0 here .perturbations"):
        reach(finger64, PinvController(finger64), targets, perturbations=[Clamp("FFJ3")],
              submovements=1)


def test_posture_memory_inside_and_on_the_limits(finger64):
    from cortex_ik.reach import posture_memory

    inside, tips = posture_memory(finger64, 512)
    again, _ = posture_memory(finger64, 512)
    assert torch.equal(inside, again)  # seeded: the same table every call
    assert inside.shape == (512, 4) and tips.shape == (512, 3)
    torch.testing.assert_close(tips, finger64.fk(inside))
    on_limit = (inside == finger64.lower) | (inside == finger64.upper)
    assert not bool(on_limit.any()) and bool((inside > finger64.lower).all() and (inside < finger64.upper).all())
    edges, _ = posture_memory(finger64, 512, margin=0.15, seed=7)
    on_limit = (edges == finger64.lower) | (edges == finger64.upper)
    assert bool((edges >= finger64.lower).all() and (edges <= finger64.upper).all())
    share = on_limit.double().mean(0)  # per joint: 0.3 / 1.3 of the widened box lies beyond a limit
    assert bool(((share - 0.3 / 1.3).abs() < 0.05).all()), share
    assert bool((on_limit.sum(-1) >= 2).any())  # postures on two limits at once: the workspace's edges
    with pytest.raises(ValueError, match="margin"):
        posture_memory(finger64, 16, margin=-0.1)


class _Weak:
    """The pseudoinverse at a fiftieth of its gain: the loop crawls (rate g0/50 = 0.8/s) and the plain settle speed
    stops it about 12 µm from the target."""

    name = "weak"

    def __init__(self, finger):
        self.pinv = PinvController(finger)

    def __call__(self, q):
        return 0.02 * self.pinv(q)

    def forward_model(self, q, gain=None):
        return self.pinv.forward_model(q, gain)


def test_a_corrective_submovement_closes_its_loop_carefully(finger64, monkeypatch):
    """A corrective submovement settles at SUBMOVEMENT_SETTLE of the settle speed and may last SUBMOVEMENT_DURATION
    times longer, so a crawl goes on to the target; with the plain loop's settings it stops short again."""
    import sys

    reach_module = sys.modules["cortex_ik.reach"]  # the package's ``reach`` is the function
    q0 = protocol.default_start(finger64)
    target = finger64.fk(finger64.clamp(q0 + 0.02))[None]  # one target near the start
    ctrl = _Weak(finger64)
    plain = reach(finger64, ctrl, target, q0, tol_mm=0.01, submovements=0)
    assert float(plain.error_mm.max()) > 0.01, "the weak loop reached: make it weaker"
    careful = reach(finger64, ctrl, target, q0, tol_mm=0.01, submovements=1)
    assert float(careful.error_mm.max()) <= 0.01 and int(careful.submovements.sum()) == 1
    monkeypatch.setattr(reach_module, "SUBMOVEMENT_SETTLE", 1.0)
    monkeypatch.setattr(reach_module, "SUBMOVEMENT_DURATION", 1.0)
    hasty = reach(finger64, ctrl, target, q0, tol_mm=0.01, submovements=1)
    assert float(hasty.error_mm.max()) > 0.01
    assert len(careful.t) > len(hasty.t)


class _Still(_Weak):
    """A loop that never moves the finger (G = 0), with the pseudoinverse's forward model for the limit plan."""

    def __call__(self, q):
        return 0.0 * self.pinv(q)


def test_a_finger_that_a_submovement_left_worse_off_goes_back_to_its_best_posture(finger64, monkeypatch):
    """A remembered posture that lies (its fingertip recorded at the target, the posture at the joints' lower limits)
    and a loop that never moves: the submovement leaves the finger far off, so it moves back, in joint space, to the
    posture where it was nearest (the start) and ends there exactly, one submovement more."""
    import sys

    reach_module = sys.modules["cortex_ik.reach"]
    q0 = protocol.default_start(finger64)
    target = finger64.fk(finger64.clamp(q0 + 0.1))[None]  # (1, 3) a few millimetres from the start
    liar = (finger64.lower[None].clone(), target.clone())  # (1, n), (1, 3)
    monkeypatch.setattr(reach_module, "_submovement_memory", lambda plant: liar)
    ctrl = _Still(finger64)
    one = reach(finger64, ctrl, target, q0, tol_mm=0.01, submovements=0)
    back = reach(finger64, ctrl, target, q0, tol_mm=0.01, submovements=1)
    far = float((finger64.fk(finger64.lower[None]) - target).norm()) * 1000.0
    assert far > float(one.error_mm[0]) + 0.01 > 1.0  # the lie puts it farther than it started
    assert int(back.submovements[0]) == 2  # to the remembered posture, and back
    assert torch.equal(back.final_q, one.final_q) and torch.equal(back.error_mm, one.error_mm)
    assert float((back.q - finger64.lower).abs().amax(-1).min()) < 1e-9  # it did go to the remembered posture
