"""LimitAware: blocked joints stop, nothing changes away from the limits, and the singular-region stall is gone."""

from __future__ import annotations

import pytest
import torch

from cortex_ik import protocol
from cortex_ik.controllers import damped_inverse, damped_step
from cortex_ik.limits import METHODS, LimitAware
from cortex_ik.reach import DirectController, DLSController, PinvController, ReachSettings, go_signal, reach

BEYOND = (1, 2)  # the singular targets the finger cannot reach (1 and 2 mm beyond the outstretched tip)
BENT = (0.0, 0.0, 0.1, 0.1)  # rad: the posture offset of the stand-in "learned" map


def bent_map(finger):
    """A stand-in learned map: G(θ) = J⁺(θ + δ) with the distal joints bent by δ.

    This is the learned map's fault near the outstretched finger (it approximates J⁺ of a slightly bent nearby
    posture), reproduced without training: the plain clamped loop stalls millimetres short.
    """
    off = torch.tensor(BENT, dtype=finger.lower.dtype)
    return DirectController(lambda q: torch.linalg.pinv(finger.jacobian(q + off)))


def controllers(finger):
    return {"pinv": PinvController(finger), "dls": DLSController(finger), "learned": bent_map(finger)}


def interior_q(finger, n, seed=0):
    g = torch.Generator().manual_seed(seed)
    u = 0.1 + 0.8 * torch.rand(n, finger.n_joints, generator=g, dtype=finger.lower.dtype)
    return finger.lower + u * (finger.upper - finger.lower)


def random_command(n, seed=1):
    g = torch.Generator().manual_seed(seed)
    return 0.1 * torch.randn(n, 3, generator=g, dtype=torch.float64)


def blocked_postures(finger, n, seed=0):
    """Postures with FFJ2 and FFJ1 on their 0 (straight) limit, FFJ3 on its lower limit in every other row."""
    q = interior_q(finger, n, seed)
    q[:, 2:] = finger.lower[2:]
    q[::2, 1] = finger.lower[1]
    return q


def plain_rate(controller, q, command):
    return (controller(q) @ command[..., None])[..., 0]


def run_loop(finger, controller, target, *, dt=0.005, steps=300):
    """A minimal GO-gated closed loop (reach()'s integration, fixed length): final tip and peak joint speed."""
    q = protocol.start_posture(dtype=finger.lower.dtype).expand(target.shape[0], -1)
    x = finger.fk(q)
    peak = torch.zeros(target.shape[0], dtype=q.dtype)
    for k in range(steps):
        command = go_signal(k * dt) * (target - x)  # (B, 3)
        if hasattr(controller, "rate"):
            dq = controller.rate(q, command) * dt
        else:
            dq = plain_rate(controller, q, command) * dt
        q_next = finger.clamp(q + dq)
        peak = torch.maximum(peak, ((q_next - q).abs() / dt).amax(-1))
        q, x = q_next, finger.fk(q_next)
    return x, peak


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", ["pinv", "dls", "learned"])
def test_identical_to_plain_controller_away_from_limits(finger64, name, method):
    ctrl = controllers(finger64)[name]
    q, u = interior_q(finger64, 64), random_command(64)
    wrapped = LimitAware(ctrl, finger64, method=method)
    assert torch.equal(wrapped.rate(q, u), plain_rate(ctrl, q, u))
    assert torch.equal(wrapped(q), ctrl(q))  # calling it is the plain G(θ)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", ["pinv", "dls", "learned"])
def test_joint_on_a_limit_never_pushed_outward(finger64, name, method):
    ctrl = controllers(finger64)[name]
    q, u = blocked_postures(finger64, 64), random_command(64)
    rate = LimitAware(ctrl, finger64, method=method).rate(q, u)
    plain = plain_rate(ctrl, q, u)
    at_lower = q <= finger64.lower
    assert (plain[at_lower] < 0).any()  # the plain plans do push some of them out
    assert (rate[at_lower] >= 0).all()
    blocked = at_lower & (plain < 0)
    assert torch.equal(rate[blocked], torch.zeros_like(rate[blocked]))
    assert torch.isfinite(rate).all()


@pytest.mark.parametrize("method", METHODS)
def test_keep_speed_never_faster_than_plain_plan(finger64, method):
    ctrl = bent_map(finger64)
    q, u = blocked_postures(finger64, 64), random_command(64)
    rate = LimitAware(ctrl, finger64, method=method, keep_speed=True).rate(q, u)
    assert (rate.norm(dim=-1) <= plain_rate(ctrl, q, u).norm(dim=-1) * (1 + 1e-12)).all()


def test_keep_speed_per_call_and_per_item(finger64):
    """rate(keep_speed=...) overrides the wrapper's setting for one call; a bool mask keeps the plain plan's speed
    on its True items and leaves the others' re-plans unscaled, row by row; anything else is a ValueError. (The
    pseudoinverse's re-plan over fewer joints is often faster than its plain plan, so the cap binds here.)"""
    ctrl, method = controllers(finger64)["pinv"], "replan"
    q, u = blocked_postures(finger64, 64), random_command(64)
    kept, free = LimitAware(ctrl, finger64, method=method, keep_speed=True), LimitAware(ctrl, finger64, method=method)
    capped, uncapped = kept.rate(q, u), free.rate(q, u)
    assert not torch.equal(capped, uncapped)  # the cap binds on some of these postures
    assert torch.equal(kept.rate(q, u, keep_speed=False), uncapped)
    assert torch.equal(free.rate(q, u, keep_speed=True), capped)
    mask = torch.arange(64) % 2 == 0
    mixed = kept.rate(q, u, keep_speed=mask)
    torch.testing.assert_close(mixed[mask], capped[mask], rtol=0, atol=1e-15)
    torch.testing.assert_close(mixed[~mask], uncapped[~mask], rtol=0, atol=1e-15)
    assert torch.equal(kept.rate(q, u, keep_speed=torch.ones(64, dtype=torch.bool)), capped)
    with pytest.raises(ValueError, match="^keep_speed: expected True, False or a bool tensor"):
        kept.rate(q, u, keep_speed="yes")
    # the default: the cap on for a projection (the paper's regime), off for a re-plan
    assert LimitAware(ctrl, finger64, method="project").keep_speed is True and free.keep_speed is False
    with pytest.raises(ValueError, match="^keep_speed: expected True, False or None"):
        LimitAware(ctrl, finger64, keep_speed=1)


def test_a_reach_keeps_its_planned_speed_around_a_limit(finger64, monkeypatch):
    """A reach that re-plans around a joint blocked at its limit does not slow the re-plan to the plain plan's joint
    speed (keep_speed is off by default for a re-plan). From FFJ3 on its lower limit, the pseudoinverse's open loop
    to the paper's 18 targets ended 12 mm short with that cap (nothing there makes up a slower movement) and ends
    within a few tenths of a millimetre without it; its closed loop reaches as many targets and settles sooner."""
    from cortex_ik import limits

    q0 = protocol.start_posture().to(torch.float64).clone()
    q0[1] = finger64.lower[1]  # FFJ3 on its lower limit
    targets = protocol.targets(finger64.fk(q0[None])[0])
    start = q0.expand(18, 4).clone()
    settings = ReachSettings(limit_method="replan")

    def both():
        with torch.no_grad():
            return (reach(finger64, PinvController(finger64), targets, start, open_loop=True, settings=settings),
                    reach(finger64, PinvController(finger64), targets, start, settings=settings))

    open_now, closed_now = both()
    plain_rate_call = limits.LimitAware.rate
    monkeypatch.setattr(limits.LimitAware, "rate", lambda self, *a, keep_speed=None, **k: plain_rate_call(
        self, *a, keep_speed=True, **k))  # the cap on every step, as before
    open_capped, closed_capped = both()
    assert float(open_capped.error_mm.mean()) > 3.0 and float(open_capped.error_mm.max()) > 10.0
    assert float(open_now.error_mm.mean()) < 0.3 and float(open_now.error_mm.max()) < 2.0
    assert int((closed_now.error_mm < 0.01).sum()) >= int((closed_capped.error_mm < 0.01).sum()) >= 15
    assert float(closed_now.steps.double().mean()) < 0.9 * float(closed_capped.steps.double().mean())


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", ["pinv", "dls", "learned"])
def test_batched_equals_per_item(finger64, name, method):
    wrapped = LimitAware(controllers(finger64)[name], finger64, method=method)
    q = torch.cat([blocked_postures(finger64, 6), interior_q(finger64, 4, seed=3)])
    u = random_command(10)
    per_item = torch.cat([wrapped.rate(q[i:i + 1], u[i:i + 1]) for i in range(q.shape[0])])
    torch.testing.assert_close(wrapped.rate(q, u), per_item)


def test_learned_rate_is_differentiable_at_a_blocked_posture(finger64):
    wrapped = LimitAware(bent_map(finger64), finger64)
    q = blocked_postures(finger64, 2)
    u = random_command(2).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda c: wrapped.rate(q, c), (u,))


def test_untrained_map_gives_zero_rate_not_nan(finger64):
    zero = DirectController(lambda q: q.new_zeros(q.shape[0], 4, 3))
    rate = LimitAware(zero, finger64).rate(blocked_postures(finger64, 4), random_command(4))
    assert torch.equal(rate, torch.zeros_like(rate))


def test_bad_arguments_raise_value_error(finger64):
    with pytest.raises(ValueError, match="method"):
        LimitAware(PinvController(finger64), finger64, method="clip")
    with pytest.raises(ValueError, match="finger"):
        LimitAware(PinvController(finger64), "finger")
    with pytest.raises(ValueError, match="iterations"):
        LimitAware(PinvController(finger64), finger64, iterations=0)
    with pytest.raises(ValueError, match="command"):
        LimitAware(PinvController(finger64), finger64).rate(interior_q(finger64, 2), torch.zeros(3, 3))


def test_singular_region_stall_is_gone_and_baselines_stay(finger64):
    """Beyond reach, the limit-aware loop ends at the outstretched tip for every controller, no faster."""
    targets = protocol.singular_targets(dtype=torch.float64)
    best = torch.tensor([0.033, 0.0, 0.191], dtype=torch.float64)  # the outstretched fingertip
    for name, ctrl in controllers(finger64).items():
        x_plain, peak_plain = run_loop(finger64, ctrl, targets)
        x_aware, peak_aware = run_loop(finger64, LimitAware(ctrl, finger64), targets)
        dist_mm = (x_aware - best).norm(dim=-1) * 1e3
        assert (dist_mm[list(BEYOND)] <= 0.5).all(), (name, dist_mm)
        assert (peak_aware[list(BEYOND)] <= 1.05 * peak_plain[list(BEYOND)]).all(), (name, peak_aware, peak_plain)
        if name == "learned":  # the plain loop stalls millimetres short: the behaviour this module fixes
            assert ((x_plain - best).norm(dim=-1)[list(BEYOND)] * 1e3 > 2.0).all()


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("batch", [(), (5,), (2, 3)])
def test_the_damped_solve_is_the_svd_closed_form_and_tends_to_the_pseudoinverse(batch, dtype):
    # J of rank 2 (a copied column and a masked one, as the re-plans over the free joints see it): the
    # plain solve of JJᵀ would fail here, while Jᵀ(JJᵀ + λ²I)⁻¹ = V diag(s / (s² + λ²)) Uᵀ and, at λ = 0, J⁺.
    g = torch.Generator().manual_seed(4)
    jac = 0.05 * torch.randn(*batch, 3, 4, generator=g, dtype=dtype).double()  # exact in either dtype
    jac[..., 2], jac[..., 3] = jac[..., 1], 0.0
    err = torch.randn(*batch, 3, generator=g, dtype=dtype).double()
    u, s, vh = torch.linalg.svd(jac, full_matrices=False)
    tol = {torch.float32: 1e-3, torch.float64: 1e-10}[dtype]  # JJᵀ + λ²I has a condition number up to ~10⁴
    for damping in (0.01, 0.002):
        expected = vh.transpose(-1, -2) @ torch.diag_embed(s / (s**2 + damping**2)) @ u.transpose(-1, -2)
        inverse = damped_inverse(jac.to(dtype), damping)  # (..., 4, 3)
        assert inverse.dtype == dtype
        torch.testing.assert_close(inverse.double(), expected, rtol=tol, atol=tol)
        torch.testing.assert_close(damped_step(jac.to(dtype), err.to(dtype), damping).double(),
                                   (expected @ err[..., None])[..., 0], rtol=tol, atol=tol)
    torch.testing.assert_close(damped_inverse(jac, 0.0), torch.linalg.pinv(jac))
    step = damped_step(jac, err, 0.0)  # the least-squares step of least norm
    torch.testing.assert_close(step, (torch.linalg.pinv(jac) @ err[..., None])[..., 0])
    torch.testing.assert_close(step[..., 1], step[..., 2])
    assert torch.equal(step[..., 3], torch.zeros_like(step[..., 3]))


def test_the_reaching_loop_and_training_take_the_limit_method(finger64, tmp_path):
    from cortex_ik.reach import ReachSettings, reach
    from cortex_ik.training import BabbleConfig, Trainer

    ctrl = bent_map(finger64)
    start = blocked_postures(finger64, 6)  # FFJ2 and FFJ1 on their limits: the plans differ from the first step
    g = torch.Generator().manual_seed(5)
    target = finger64.fk(start) + 0.01 * torch.randn(6, 3, generator=g, dtype=torch.float64)
    runs = {}
    for method in METHODS:
        runs[method] = reach(finger64, ctrl, target, start, limit_method=method).q
        direct = reach(finger64, LimitAware(ctrl, finger64, method=method), target, start).q
        assert torch.equal(runs[method], direct)
    assert float((runs["project"][-1] - runs["replan"][-1]).abs().max()) > 1e-6
    with pytest.raises(ValueError, match="limit_method: expected one of project, replan, got 'mixed'"):
        ReachSettings(limit_method="mixed")
    with pytest.raises(ValueError, match="limit_method: expected one of project, replan"):
        BabbleConfig(limit_method="mixed").validate()
    trainer = Trainer(BabbleConfig(movements=200, eval_points=1, n_basis=8, limit_method="replan"))
    assert trainer.evaluator.settings.limit_method == "replan"


def test_the_map_forward_model_of_a_one_joint_finger_is_its_pseudoinverse():
    """G⁺ of a rank-1 G (a 1-joint finger padded to 2 slots, as the Inspire index finger's learned map) whose 3×3
    normal matrix rounds to an exact zero pivot: the item falls back to pinv, the others are bit for bit the solve."""
    from cortex_ik.controllers import learned_forward_model

    bad = torch.tensor([[-6.161264624268936, 5.242160873968237, 0.18298717159324895], [0.0, 0.0, 0.0]],
                       dtype=torch.float64)
    gt = bad.T
    ridge = torch.finfo(torch.float64).eps * (gt @ bad).diagonal().mean() + torch.finfo(torch.float64).tiny
    assert int(torch.linalg.solve_ex(gt @ bad + ridge * torch.eye(3, dtype=torch.float64), gt)[1]) != 0
    good = torch.randn(3, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64)[:2]
    out = learned_forward_model(torch.stack([bad, good]))
    torch.testing.assert_close(out[0], torch.linalg.pinv(bad), rtol=0, atol=1e-15)
    assert torch.equal(out[1], learned_forward_model(good[None])[0])
    assert bool(torch.isfinite(out).all())


def test_a_vanishingly_small_map_gives_a_finite_projection_not_a_singular_solve(finger64):
    """G ~ 1e-145 makes G⁺ ~ 1e144: beside (AS)(AS)ᵀ the projection's ε² damping is lost and, with one free joint,
    the 3 × 3 solve can meet an exact zero pivot (test_properties found one). Such an item's projection comes from
    the pseudoinverse: a finite rate, never an error; the other items are solved as before."""
    big = torch.tensor([2.0**470, 2.0**471, 2.0**472], dtype=torch.float64)  # exact in binary: (AS)(AS)ᵀ is rank 1
    model = torch.stack([torch.eye(3, 4, dtype=torch.float64) * 0.05, torch.eye(3, 4, dtype=torch.float64) * 0.05])
    model[0, :, 1] = big
    gain = torch.linalg.pinv(model)  # (2, 4, 3): item 0's entries ~1e-142
    free = torch.tensor([[False, True, False, False], [True, True, True, True]])
    command = torch.tensor([[-0.0013, -0.0005, -0.0036], [0.001, 0.002, -0.001]], dtype=torch.float64)
    masked = model[:1] * free[:1, None, :].to(model.dtype)
    with pytest.raises(RuntimeError):  # the plain solve of item 0 fails
        torch.linalg.solve(masked @ masked.mT + 1e-8 * torch.eye(3, dtype=torch.float64), command[:1, :, None])
    aware = LimitAware(PinvController(finger64), finger64, method="project")
    rate = aware._project(gain, model, free, command)
    assert bool(torch.isfinite(rate).all())
    v = big / big.norm()
    torch.testing.assert_close(rate[0], gain[0] @ (v * (v @ command[0])))  # the projection onto A·S's range
    torch.testing.assert_close(rate[1], aware._project(gain[1:], model[1:], free[1:], command[1:])[0], rtol=0, atol=0)


@pytest.mark.parametrize("method", METHODS)
def test_a_hand_plans_only_its_blocked_pairs_with_the_whole_batchs_answer(method, monkeypatch):
    """Where only some (item, finger) pairs of a hand's batch have a blocked joint, LimitAware plans those pairs
    alone (with the controller's forward_model_of_fingers); the rates are the whole-batch plan's to the batched
    solves' rounding, and a controller without that method (the pseudoinverse) takes the whole-batch path."""
    from cortex_ik.direct import DirectNet, PositionModel
    from cortex_ik.hand import Hand

    hand = Hand(dtype=torch.float64)
    gen = torch.Generator().manual_seed(3)
    net = DirectNet(hand.lower, hand.upper, joint_mask=hand.joint_mask, n_basis=8, dtype=torch.float64,
                    generator=gen)
    fwd = PositionModel(hand.lower, hand.upper, joint_mask=hand.joint_mask, n_basis=8, dtype=torch.float64,
                        generator=gen)
    with torch.no_grad():
        for m in (net, fwd):
            m.w.copy_(torch.randn(m.w.shape, generator=gen, dtype=torch.float64) * 0.05)
    q = protocol.default_start(hand).expand(6, *hand.lower.shape).clone()  # LFJ5 on its lower limit
    q[:, :3] += 0.05 * torch.rand(6, 3, hand.width, generator=gen, dtype=torch.float64) * hand.joint_mask[:3]
    command = torch.randn(6, hand.n_fingers, 3, generator=gen, dtype=torch.float64) * 0.01
    calls = []
    for ctrl in (DirectController(net, fwd), DirectController(net), PinvController(hand)):
        limited = LimitAware(ctrl, hand, method=method)
        with torch.no_grad():
            subset = limited._blocked_items(q, ctrl(q), _blocked(limited, q, command))
            calls.append(subset is not None)
            keep = torch.tensor([True, False] * 3)  # per item, as the reaching loop passes it
            fast = limited.rate(q, command)
            fast_kept = limited.rate(q, command, keep_speed=keep)
            with monkeypatch.context() as m:
                m.setattr(LimitAware, "_blocked_items", lambda self, *a: None)
                whole = limited.rate(q, command)
                whole_kept = limited.rate(q, command, keep_speed=keep)
        torch.testing.assert_close(fast, whole, rtol=1e-12, atol=1e-15)  # rates ~0.1-1 rad/s
        torch.testing.assert_close(fast_kept, whole_kept, rtol=1e-12, atol=1e-15)
        assert not torch.equal(fast, (ctrl(q) @ command[..., None])[..., 0])  # some finger was re-planned
    assert calls == [True, True, False]


def _blocked(limited, q, command):
    plain = (limited.controller(q) @ command[..., None])[..., 0]
    at_lower, at_upper = q <= limited.finger.lower + limited.tol_rad, q >= limited.finger.upper - limited.tol_rad
    return torch.where(plain < 0, at_lower, at_upper & (plain > 0))
