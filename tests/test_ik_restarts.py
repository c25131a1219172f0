"""DirectIK's restarts: a finger that misses its target is solved again from the table postures nearest it."""

from __future__ import annotations

import pytest
import torch

from conftest import babble
from cortex_ik import DirectIK
from cortex_ik.hand import Hand
from cortex_ik.ik import RESTART_TOL_M


@pytest.fixture(scope="module")
def model(finger64):
    return finger64, babble(finger64)


@pytest.fixture(scope="module")
def shadow_hand():
    hand = Hand(dtype=torch.float64)
    return hand, babble(hand, n_basis=32, cycles=20)


def box_postures(plant, n: int, seed: int) -> torch.Tensor:
    """(n, *C, W) postures drawn uniformly over the whole joint box (padding slots stay 0)."""
    gen = torch.Generator().manual_seed(seed)
    u = torch.rand(n, *plant.lower.shape, generator=gen, dtype=plant.lower.dtype)
    return plant.lower + (plant.upper - plant.lower) * u


def tip_error(layer: DirectIK, q: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    return (layer.plant.fk(layer._padded(q)) - target).norm(dim=-1)


@pytest.fixture(scope="module")
def misses(model):
    """Reachable targets on which one solve from the default start stops short, and those it reaches."""
    finger, net = model
    targets = finger.fk(box_postures(finger, 2000, seed=3))
    layer = DirectIK(finger, net, restarts=0)
    with torch.no_grad():
        q = layer(targets)
    missed = tip_error(layer, q, targets) > RESTART_TOL_M
    assert 1 <= int(missed.sum()) <= 40  # the case exists (a handful of the 2000 on this network)
    return targets, missed, q


def test_restarts_turn_misses_into_hits_and_leave_the_hits_bit_for_bit(model, misses):
    finger, net = model
    targets, missed, plain = misses
    layer = DirectIK(finger, net)  # the default restarts
    assert layer.restarts >= 1
    with torch.no_grad():
        q = layer(targets)
    assert bool((tip_error(layer, q, targets) <= RESTART_TOL_M).all())
    assert torch.equal(q[~missed], plain[~missed])
    assert bool(((q >= finger.lower) & (q <= finger.upper)).all())


def test_targets_out_of_reach_keep_their_first_answer(model):
    finger, net = model
    far = torch.tensor([[0.033, 0.0, 0.30], [0.5, 0.5, 0.5], [0.033, 0.0, 0.195], [0.033, -0.12, 0.12]],
                       dtype=torch.float64)
    with torch.no_grad():
        plain = DirectIK(finger, net, restarts=0)(far)
        q = DirectIK(finger, net, restarts=4)(far)
    assert torch.equal(q, plain)


def test_warm_started_calls_and_few_polish_steps_get_no_restarts(model, misses):
    finger, net = model
    targets, missed, plain = misses
    layer = DirectIK(finger, net)
    with torch.no_grad():
        warm = layer(targets[missed], q0=layer.q0)  # a call given q0 is a warm start
        assert torch.equal(warm, DirectIK(finger, net, restarts=0)(targets[missed]))
        assert bool((tip_error(layer, warm, targets[missed]) > RESTART_TOL_M).all())
        assert bool((tip_error(layer, layer(targets[missed]), targets[missed]) <= RESTART_TOL_M).all())  # cold
        short = DirectIK(finger, net, polish_steps=1)
        assert torch.equal(short(targets[missed]), DirectIK(finger, net, polish_steps=1, restarts=0)(targets[missed]))


def test_restarted_solve_is_the_same_with_autograd_and_differentiable(model, misses):
    finger, net = model
    targets, missed, _ = misses
    layer = DirectIK(finger, net, tol=0.0)  # every step runs, with autograd or without
    x = targets[missed][:2].clone().requires_grad_(True)
    q = layer(x)
    with torch.no_grad():
        untaped = layer(x)
    torch.testing.assert_close(q.detach(), untaped, rtol=0, atol=1e-12)
    assert bool((tip_error(layer, q.detach(), x.detach()) <= RESTART_TOL_M).all())
    assert torch.autograd.gradcheck(layer, (x[:1],), eps=1e-6, atol=1e-5, rtol=1e-4)


def test_hand_restarts_are_per_finger_and_the_fused_path_agrees(shadow_hand):
    hand, net = shadow_hand
    targets = hand.fk(box_postures(hand, 400, seed=5) * hand.joint_mask)
    plain_layer = DirectIK(hand, net, restarts=0, fused=False)
    with torch.no_grad():
        plain = plain_layer._padded(plain_layer(targets))
        missed = tip_error(plain_layer, plain_layer._flat(plain), targets) > RESTART_TOL_M  # (B, F)
        assert int(missed.sum()) >= 1
        rows = missed.any(1).nonzero()[:, 0][:16]
        general = DirectIK(hand, net, fused=False)
        fused = DirectIK(hand, net)
        q_general = general(targets)
        q_fused = fused(targets[rows])  # at most 16 frames: the NumPy path, restarted through the general code
    after = tip_error(general, q_general, targets)
    assert int((after > RESTART_TOL_M).sum()) < int(missed.sum())
    # Fingers that reached their targets the first time keep their joints, whatever their frame's other fingers do.
    kept = general._padded(q_general)[~missed]
    assert torch.equal(kept, plain[~missed])
    # Where the solves converge the two paths agree within what the early exit leaves (tips within 1e-8 m).
    converged = (after[rows] <= RESTART_TOL_M) & (tip_error(fused, q_fused, targets[rows]) <= RESTART_TOL_M)
    assert int(converged.sum()) > int(converged.numel()) // 2
    torch.testing.assert_close(fused._padded(q_fused)[converged], general._padded(q_general[rows])[converged],
                               rtol=0, atol=1e-7)


def test_restarts_must_be_a_non_negative_integer(model):
    finger, net = model
    for bad in (-1, 1.5, "2"):
        with pytest.raises(ValueError, match="restarts"):
            DirectIK(finger, net, restarts=bad)
