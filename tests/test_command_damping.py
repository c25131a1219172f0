"""Command-scaled damping (:func:`cortex_ik.controllers.command_damping`): a damped inverse keeps its full λ for a
movement's fast commands and less near the target, so the closed loop no longer crawls and settles short of a
reachable target along a nearly singular direction, while the joint rate stays bounded."""

from __future__ import annotations

import pytest
import torch

from cortex_ik import protocol
from cortex_ik.controllers import (
    DAMPING_FLOOR,
    DAMPING_FLOOR_DEFAULT,
    DAMPING_SPEED_M_S,
    CorrectedController,
    DLSController,
    ForwardModelController,
    command_damping,
    damped_inverse,
    damped_step,
)
from cortex_ik.direct import DirectNet, PositionModel
from cortex_ik.kinematics import Finger
from cortex_ik.limits import LimitAware
from cortex_ik.reach import reach

F64 = torch.float64
#: A start of the Shadow first finger from which one of its 18 posture targets ends 0.028 mm short with A = J and a
#: fixed λ (the Shadow hand's ring finger from eval/starts.py's random start 3 shows the same with its learned A)
TOL_MM = 0.01  # eval/starts.py's
CURLED = (0.012341596109160746, 0.8597726401896032, 0.6128565967954123, 0.8457513553336914)


def test_the_damping_is_full_for_fast_commands_proportional_below_and_floored():
    lam = 0.002
    floor = DAMPING_FLOOR[F64]
    speeds = torch.tensor([2.0, 1.0, 0.5, 0.1, floor / 2, 0.0], dtype=F64) * DAMPING_SPEED_M_S
    command = torch.stack([speeds, torch.zeros_like(speeds), torch.zeros_like(speeds)], -1)  # (6, 3)
    got = command_damping(lam, command)
    assert got.shape == (6, 1, 1)
    want = torch.tensor([1.0, 1.0, 0.5, 0.1, floor, floor], dtype=F64) * lam
    torch.testing.assert_close(got[:, 0, 0], want, rtol=1e-14, atol=0)
    # float32's floor is higher: its solve must still see λ²I beside AAᵀ
    low = command_damping(lam, command.float())[-1, 0, 0]
    assert float(low) == pytest.approx(DAMPING_FLOOR_DEFAULT * lam, rel=1e-6) and DAMPING_FLOOR_DEFAULT > floor
    hand = torch.full((2, 5, 3), 0.01, dtype=F64)  # (B, F, 3) → (B, F, 1, 1)
    assert command_damping(lam, hand).shape == (2, 5, 1, 1)


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("n", [1, 3, 4])
def test_the_joint_rate_stays_bounded_however_small_the_command(n, dtype):
    """‖Aᵀ(AAᵀ + λ(u)²I)⁻¹u‖ ≤ max(‖u‖, U)/(2λ) for any A, rank-deficient and nearly singular ones included, and the
    solve never fails (float32 included: a one-joint finger's AAᵀ has rank 1)."""
    gen = torch.Generator().manual_seed(0)
    lam = 0.002
    a = torch.randn(64, 3, n, generator=gen, dtype=F64) * 0.05
    a[::4, :, -1] = 0.0  # a blocked column
    a[1::4] *= torch.tensor([1.0, 1.0, 1e-4], dtype=F64)[:, None]  # a nearly singular row space
    direction = torch.nn.functional.normalize(torch.randn(64, 3, generator=gen, dtype=F64), dim=-1)
    a, direction = a.to(dtype), direction.to(dtype)
    slack = 1e-9 if dtype == torch.float64 else 1e-2
    for speed in torch.logspace(-9, 0, 10, dtype=F64):
        u = direction * float(speed)
        dq = damped_step(a, u, command_damping(lam, u))
        bound = max(float(speed), DAMPING_SPEED_M_S) / (2 * lam)
        assert float(dq.norm(dim=-1).max()) <= bound * (1 + slack)
        assert bool(torch.isfinite(dq).all())
    if dtype == torch.float32:
        return
    # and the matrix form is the same solve
    u = direction * 1e-4
    torch.testing.assert_close((damped_inverse(a, command_damping(lam, u)) @ u[..., None])[..., 0],
                               damped_step(a, u, command_damping(lam, u)), rtol=1e-6, atol=1e-12)


def _exact(finger: Finger):
    return lambda q: finger.jacobian(q)  # a forward model with no error: the loop's own shortfall alone is seen


def test_a_reach_along_a_nearly_singular_direction_closes_instead_of_settling_short():
    finger = Finger(dtype=F64)
    start = torch.tensor(CURLED, dtype=F64)
    targets = protocol.posture_targets(finger, start)  # (18, 3), reachable by construction
    q0 = start.expand(18, 4)
    results = {}
    for scale in (False, True):
        for name, ctrl in (("forward", ForwardModelController(_exact(finger), scale_damping=scale)),
                           ("corrected", CorrectedController(lambda q: torch.zeros(*q.shape, 3, dtype=F64),
                                                             _exact(finger), scale_damping=scale))):
            with torch.no_grad():
                results[name, scale] = reach(finger, ctrl, targets, q0)
    for name in ("forward", "corrected"):
        fixed, scaled = results[name, False], results[name, True]
        assert int((fixed.error_mm <= TOL_MM).sum()) == 17 and float(fixed.error_mm.max()) > 0.02  # settled short
        assert float(scaled.error_mm.max()) < 0.001
        assert int(scaled.steps.max()) < int(fixed.steps.max())  # and sooner
        # as fast as before where it matters: the peak joint speed of the movement is the fixed λ's
        assert float(scaled.peak_joint_speed.max()) <= 1.01 * float(fixed.peak_joint_speed.max())


def test_a_replan_around_a_limit_closes_more_reaches():
    """A DLS re-plan over the free joints (λ = 5 mm) from near the straight, limited finger."""
    finger = Finger(dtype=F64)
    gen = torch.Generator().manual_seed(0)
    span = finger.upper - finger.lower
    corner = finger.lower + span * torch.tensor([0.5, 0.0, 0.0, 0.0], dtype=F64)
    start = corner + torch.rand(64, 4, generator=gen, dtype=F64) * torch.tensor([0.2, 0.15, 0.15, 0.15], dtype=F64)
    targets = finger.fk(finger.clamp(start + (torch.rand(64, 4, generator=gen, dtype=F64) - 0.5) * 0.6))
    reached = {}
    for scale in (False, True):
        ctrl = LimitAware(DLSController(finger), finger, method="replan", scale_damping=scale)
        with torch.no_grad():
            reached[scale] = reach(finger, ctrl, targets, start).error_mm <= TOL_MM
    assert int(reached[True].sum()) >= int(reached[False].sum()) + 5
    assert bool(reached[True][reached[False]].all())  # none it reached before is lost


def test_scale_damping_off_is_the_fixed_damping_bit_for_bit():
    finger = Finger(dtype=F64)
    gen = torch.Generator().manual_seed(1)
    q = finger.lower + torch.rand(8, 4, generator=gen, dtype=F64) * (finger.upper - finger.lower)
    u = torch.randn(8, 3, generator=gen, dtype=F64) * 1e-3
    fixed = ForwardModelController(_exact(finger), scale_damping=False)
    assert torch.equal(fixed.gain_for(q, u), fixed(q))
    gain = torch.randn(8, 4, 3, generator=gen, dtype=F64)
    corrected = CorrectedController(lambda _q: gain, _exact(finger), scale_damping=False)
    assert torch.equal(corrected.gain_for(q, u), corrected(q))
    # and on: the inverse damped per item by λ(u)
    scaled = ForwardModelController(_exact(finger))
    torch.testing.assert_close(scaled.gain_for(q, u), damped_inverse(finger.jacobian(q), command_damping(0.002, u)),
                               rtol=0, atol=0)


def test_a_replan_of_a_fast_command_is_the_fixed_dampings_bit_for_bit():
    """λ(u) = λ for ‖u‖ ≥ U: a movement's fast commands are re-planned as before; only the slow ones change."""
    finger = Finger(dtype=F64)
    gen = torch.Generator().manual_seed(2)
    q = finger.lower + torch.rand(64, 4, generator=gen, dtype=F64) * (finger.upper - finger.lower)
    q[:, 2:] = 0.0  # FFJ2 and FFJ1 on their lower (straight) limits
    direction = torch.nn.functional.normalize(torch.randn(64, 3, generator=gen, dtype=F64), dim=-1)
    fixed = LimitAware(DLSController(finger), finger, method="replan", scale_damping=False)
    scaled = LimitAware(DLSController(finger), finger, method="replan")
    plain = DLSController(finger)
    fast, slow = direction * 2 * DAMPING_SPEED_M_S, direction * 0.05 * DAMPING_SPEED_M_S
    assert torch.equal(scaled.rate(q, fast), fixed.rate(q, fast))
    replanned = ((plain(q) @ slow[..., None])[..., 0][:, 2:] < 0).any(-1)  # the plain plan pushes a joint out
    assert 8 <= int(replanned.sum()) < 64
    got, was = scaled.rate(q, slow), fixed.rate(q, slow)
    assert torch.equal(got[~replanned], was[~replanned])  # no limit in the way: the plain plan, either way
    assert bool(((got - was).norm(dim=-1)[replanned] > 0).all())


def test_gradcheck_of_the_command_scaled_corrected_map():
    finger = Finger(dtype=F64)
    gen = torch.Generator().manual_seed(0)
    net = DirectNet(finger.lower, finger.upper, n_basis=3, generator=gen, dtype=F64)
    model = PositionModel(finger.lower, finger.upper, n_basis=3, generator=gen, dtype=F64)
    with torch.no_grad():
        for p in (net.w, net.z, model.w, model.z):
            p.normal_(generator=gen)
    ctrl = CorrectedController(net, model)
    q = (finger.lower + torch.tensor([0.3, 0.4, 0.5, 0.6], dtype=F64) * (finger.upper - finger.lower)).expand(2, 4)
    u = torch.tensor([[0.004, -0.002, 0.001], [0.0, 0.01, 0.003]], dtype=F64)  # between the floor and the full λ
    assert torch.autograd.gradcheck(ctrl.gain_for, (q.clone().requires_grad_(True), u.requires_grad_(True)))


def test_bad_flags_are_named():
    finger = Finger(dtype=F64)
    for build in (lambda: ForwardModelController(_exact(finger), scale_damping="yes"),
                  lambda: CorrectedController(_exact(finger), _exact(finger), scale_damping=1),
                  lambda: LimitAware(DLSController(finger), finger, scale_damping=None)):
        with pytest.raises(ValueError, match="^scale_damping: expected True or False, got") as err:
            build()
        assert "\n" not in str(err.value)


def test_the_loop_setting_turns_it_off_for_the_whole_loop():
    """``reach(..., scale_damping=False)`` (``ReachSettings.scale_damping``) reaches as the fixed-λ controllers do,
    limit-aware or not; on, the loop without ``LimitAware`` uses the command-damped matrix too."""
    finger = Finger(dtype=F64)
    start = torch.tensor(CURLED, dtype=F64)
    targets, q0 = protocol.posture_targets(finger, start), start.expand(18, 4)
    scaled, fixed = ForwardModelController(_exact(finger)), ForwardModelController(_exact(finger), scale_damping=False)
    with torch.no_grad():
        for aware in (True, False):
            off = reach(finger, scaled, targets, q0, scale_damping=False, limit_aware=aware)
            was = reach(finger, fixed, targets, q0, limit_aware=aware)
            torch.testing.assert_close(off.error_mm, was.error_mm, rtol=0, atol=0)
            assert float(off.error_mm.max()) > 0.02
            on = reach(finger, scaled, targets, q0, limit_aware=aware)
            assert float(on.error_mm.max()) < 0.001
    with pytest.raises(ValueError, match="^scale_damping: expected True or False, got 'no'$"):
        reach(finger, scaled, targets, q0, scale_damping="no")
