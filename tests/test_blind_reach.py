"""Reaching without vision: ``reach(..., internal_model=P)`` closes the loop on a learned position model read at the
sensed joint angles, and reports where the fingertip truly ends."""

from __future__ import annotations

import pytest
import torch

from cortex_ik.babbling import LeastSquaresLearner
from cortex_ik.controllers import ForwardModelController
from cortex_ik.direct import DirectNet, PositionModel
from cortex_ik.hand import Hand
from cortex_ik.kinematics import Finger
from cortex_ik.perturb import Noise
from cortex_ik.protocol import default_start, finger_targets
from cortex_ik.reach import PinvController, blind_errors, reach
from cortex_ik.training import POSITION_RIDGE

F64 = torch.float64


def _fitted(plant, n_basis: int = 32, n: int = 3000) -> PositionModel:
    """A position model fitted by least squares to where the fingertip is at ``n`` random postures."""
    gen = torch.Generator().manual_seed(0)
    lower, upper = plant.lower, plant.upper
    q = lower + torch.rand(n, *lower.shape, generator=gen, dtype=F64) * (upper - lower)
    x = plant.fk(q)
    model = PositionModel(lower, upper, joint_mask=getattr(plant, "joint_mask", None), n_basis=n_basis, dtype=F64,
                          generator=torch.Generator().manual_seed(1))
    learner = LeastSquaresLearner(model, ridge=POSITION_RIDGE["float64"])
    for chunk in range(0, n, 500):
        learner.step(q[chunk:chunk + 500], x[chunk:chunk + 500], torch.ones(*x[chunk:chunk + 500].shape[:-1], 1,
                                                                             dtype=F64), solve=False)
    learner.sync()
    return model.requires_grad_(False)


@pytest.fixture(scope="module")
def finger_and_model():
    finger = Finger(dtype=F64)
    return finger, _fitted(finger)


def test_the_blind_loop_lands_where_the_model_says_the_target_is(finger_and_model):
    """The loop settles where P puts the fingertip on the target; the reported error is the true one, which is
    then the model's own error there; and the trajectory's fingertips are the true ones of its postures."""
    finger, model = finger_and_model
    q0 = default_start(finger)
    targets = finger_targets(finger, q0)[0]
    with torch.no_grad():
        result = reach(finger, ForwardModelController(model), targets, q0, internal_model=model)
        seen = (model.position(result.final_q) - targets).norm(dim=-1) * 1000
        truth = (finger.fk(result.final_q) - targets).norm(dim=-1) * 1000
        model_error = (model.position(result.final_q) - finger.fk(result.final_q)).norm(dim=-1) * 1000
    assert float(seen.max()) < 0.01  # it reached what it sees
    torch.testing.assert_close(result.error_mm, truth, rtol=0, atol=1e-12)
    assert float((truth - model_error).abs().max()) < 0.01
    assert 0.0 < float(truth.mean()) < 0.5  # blind, so the model's error remains, and it is small
    torch.testing.assert_close(result.x, finger.fk(result.q), rtol=0, atol=1e-12)


def test_blind_errors_are_the_blind_reachs_without_its_trajectory(finger_and_model):
    finger, model = finger_and_model
    q0 = default_start(finger)
    targets = finger_targets(finger, q0)[0]
    ctrl = ForwardModelController(model)
    full = reach(finger, ctrl, targets, q0, internal_model=model).error_mm
    torch.testing.assert_close(blind_errors(finger, ctrl, targets, q0, internal_model=model), full, rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match="internal_model: expected a PositionModel"):
        blind_errors(finger, ctrl, targets, q0, internal_model=None)


def test_a_biased_model_moves_the_blind_reach_by_its_bias_and_vision_is_untouched(finger_and_model):
    """Every local model shifted 1 mm along x shifts P by exactly that (the activations sum to 1): the blind reach
    then ends 1 mm off, the other way, while the loop with vision is bit for bit the plain loop."""
    finger, model = finger_and_model
    biased = PositionModel(finger.lower, finger.upper, n_basis=32, dtype=F64)
    biased.load_state_dict(model.state_dict())
    with torch.no_grad():
        biased.w[0] += 1e-3  # the x output of every local model
    q0 = default_start(finger)
    targets = finger_targets(finger, q0)[0]
    ctrl = ForwardModelController(model)
    with torch.no_grad():
        plain = reach(finger, ctrl, targets, q0)
        blind = reach(finger, ctrl, targets, q0, internal_model=model)
        shifted = reach(finger, ctrl, targets, q0, internal_model=biased)
    offset = (finger.fk(shifted.final_q) - finger.fk(blind.final_q))  # (18, 3)
    torch.testing.assert_close(offset, torch.tensor([-1e-3, 0.0, 0.0], dtype=F64).expand(18, 3), rtol=0, atol=5e-5)
    assert float(shifted.error_mm.min()) > 0.9
    again = reach(finger, ctrl, targets, q0)
    assert torch.equal(plain.final_q, again.final_q) and float(plain.error_mm.max()) < 0.01


def test_a_hand_reaches_blind_with_corrective_submovements_and_the_pseudoinverse():
    """A hand's fingers reach blind at once, and any controller may steer while the model is what the loop sees.
    Movements cut short (0.5 s) leave seen misses; corrective submovements see them on the model and finish them
    there, from the model's memory of postures."""
    hand = Hand("robots/shadow_hand.urdf", dtype=F64)
    model = _fitted(hand, n_basis=24, n=2000)
    q0 = default_start(hand)
    targets = torch.stack([finger_targets(f, q0[i, : f.n_joints])[0] for i, f in enumerate(hand.fingers)], 1)[:6]
    with torch.no_grad():
        for ctrl in (ForwardModelController(model), PinvController(hand)):
            short = reach(hand, ctrl, targets, q0, internal_model=model, tol_mm=0.01, max_duration=0.5,
                              submovements=0)
            result = reach(hand, ctrl, targets, q0, internal_model=model, submovements=2, tol_mm=0.01,
                           max_duration=0.5)
            assert result.error_mm.shape == (6, 5)
            truth = (hand.fk(result.final_q) - result.target).norm(dim=-1) * 1000
            torch.testing.assert_close(result.error_mm, truth, rtol=0, atol=1e-12)
            seen_short = (model.position(short.final_q) - targets).norm(dim=-1) * 1000
            seen = (model.position(result.final_q) - targets).norm(dim=-1) * 1000
            made = result.submovements > 0
            assert bool(made.any()) and bool((seen_short[made] > 0.01).all())  # only the seen misses moved again
            assert bool((result.submovements[~made] == 0).all())
            assert float(seen_short.max()) > 1.0 and float(seen.max()) < 0.1
            assert float(result.error_mm.max()) < 2.0
            inside = (result.q >= hand.lower - 1e-12) & (result.q <= hand.upper + 1e-12)
            assert bool(inside.all())


def test_bad_internal_models_and_combinations_are_refused(finger_and_model):
    finger, model = finger_and_model
    q0 = default_start(finger)
    target = finger.fk(q0)[None]
    ctrl = ForwardModelController(model)
    g = DirectNet(finger.lower, finger.upper, n_basis=4, dtype=F64)
    with pytest.raises(ValueError, match="internal_model: expected a PositionModel"):
        reach(finger, ctrl, target, q0, internal_model=g)
    hand = Hand("robots/shadow_hand.urdf", dtype=F64)
    other = PositionModel(hand.lower, hand.upper, joint_mask=hand.joint_mask, n_basis=4, dtype=F64)
    shapes = r"internal_model: expected a model of this plant's .* \(4,\), got one of \(5, 5\)"
    with pytest.raises(ValueError, match=shapes):
        reach(finger, ctrl, target, q0, internal_model=other)
    with pytest.raises(ValueError, match="internal_model: expected the plant's dtype"):
        reach(finger, ctrl, target, q0, internal_model=PositionModel(finger.lower, finger.upper, n_basis=4,
                                                                      dtype=torch.float32))
    with pytest.raises(ValueError, match=r"internal_model: expected None here \(an open-loop reach senses nothing\)"):
        reach(finger, ctrl, target, q0, internal_model=model, open_loop=True)
    with pytest.raises(ValueError, match="internal_model: expected None here"):
        reach(finger, ctrl, target, q0, internal_model=model, perturbations=[Noise(0.1, seed=0)])
