"""The product-of-exponentials fast path of Finger against pytorch_kinematics, the reference."""

from __future__ import annotations

import pytest
import torch

from conftest import PLANAR_URDF, random_q
from cortex_ik.kinematics import Finger


@pytest.fixture(scope="module", params=["shadow", "planar"])
def pair(request):
    """(fast, pk reference) fingers in float64."""
    if request.param == "shadow":
        return Finger(dtype=torch.float64), Finger(fast=False, dtype=torch.float64)
    planar = Finger(PLANAR_URDF, "tool", dtype=torch.float64)
    return planar, Finger(PLANAR_URDF, "tool", fast=False, dtype=torch.float64)


def wide_q(finger: Finger, n: int, seed: int = 0) -> torch.Tensor:
    """Joint angles inside and well outside the limits (the formulas must not depend on them)."""
    gen = torch.Generator().manual_seed(seed)
    return (2 * torch.rand(n, finger.n_joints, generator=gen, dtype=torch.float64) - 1) * 3.5


def test_fast_is_the_default_and_pk_stays_available(pair):
    fast, ref = pair
    assert fast.fast and not ref.fast


@pytest.mark.parametrize("sample", [random_q, wide_q])
def test_fast_fk_equals_pytorch_kinematics(pair, sample):
    fast, ref = pair
    q = sample(fast, 2000)
    assert float((fast.fk(q) - ref.fk(q)).abs().max()) < 1e-12


@pytest.mark.parametrize("sample", [random_q, wide_q])
def test_fast_jacobian_equals_pytorch_kinematics(pair, sample):
    fast, ref = pair
    q = sample(fast, 2000, seed=1)
    assert float((fast.jacobian(q) - ref.jacobian(q)).abs().max()) < 1e-12
    tip, jac = fast.fk_and_jacobian(q)
    assert float((tip - ref.fk(q)).abs().max()) < 1e-12
    assert float((jac - ref.jacobian(q)).abs().max()) < 1e-12
    tip_ref, jac_ref = ref.fk_and_jacobian(q)
    assert float((tip_ref - tip).abs().max()) < 1e-12 and float((jac_ref - jac).abs().max()) < 1e-12


def test_small_batches_equal_the_reference_and_follow_in_place_edits(pair):
    """Below VECTOR_MIN_BATCH the tip comes from each joint's folded matrix R_j + sin q R_j K_j + (1 − cos q) R_j K_j²
    (cached): it equals pytorch_kinematics and the large-batch path, and on a hand whose offsets rotate, an
    in-place edit of a fixed rotation reaches it as it reaches the large-batch path."""
    from cortex_ik.hand import Hand
    from cortex_ik.kinematics import VECTOR_MIN_BATCH

    fast, ref = pair
    q = wide_q(fast, 2 * VECTOR_MIN_BATCH, seed=3)

    def small(plant, q):
        return torch.cat([plant.fk(q[i: i + 16]) for i in range(0, q.shape[0], 16)])

    assert float((small(fast, q) - ref.fk(q)).abs().max()) < 1e-12
    hand = Hand(dtype=torch.float64)
    assert hand.geometry.rotates
    qh = (torch.rand(VECTOR_MIN_BATCH, *hand.lower.shape, generator=torch.Generator().manual_seed(4),
                     dtype=torch.float64) * (hand.upper - hand.lower) + hand.lower)
    assert float((small(hand, qh) - hand.fk(qh)).abs().max()) < 1e-12
    before = small(hand, qh)
    c, s = torch.cos(torch.tensor(0.3, dtype=torch.float64)), torch.sin(torch.tensor(0.3, dtype=torch.float64))
    turn = torch.tensor([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
    hand.geometry.rot[:, 1] = turn @ hand.geometry.rot[:, 1]
    after = small(hand, qh)
    assert float((after - before).abs().max()) > 1e-3  # the edit moved the tips
    assert float((after - hand.fk(qh)).abs().max()) < 1e-12  # as the large-batch path, which reads rot itself


def test_autograd_of_fast_fk_equals_its_jacobian(pair):
    fast, _ = pair
    q = random_q(fast, 5, seed=2)
    auto = torch.stack([torch.autograd.functional.jacobian(fast.fk, qi) for qi in q])
    torch.testing.assert_close(auto, fast.jacobian(q), rtol=0, atol=1e-13)
    assert torch.autograd.gradcheck(fast.fk, (q.clone().requires_grad_(True),))
    assert torch.autograd.gradgradcheck(fast.fk, (q.clone().requires_grad_(True),))


@pytest.mark.parametrize("shape", [(4,), (1, 4), (3, 5, 4), (0, 4)])
def test_fast_path_keeps_batch_shapes(shape):
    finger = Finger(dtype=torch.float64)
    q = torch.zeros(shape, dtype=torch.float64)
    assert finger.fk(q).shape == (*shape[:-1], 3)
    assert finger.jacobian(q).shape == (*shape[:-1], 3, 4)


def test_state_dict_is_unchanged_and_to_moves_the_fast_path_constants():
    finger = Finger(dtype=torch.float64)
    assert set(finger.state_dict()) == {"lower", "upper"}
    q = random_q(finger, 10, seed=3)
    expected = finger.fk(q)
    finger.to(torch.float32)
    assert all(b.dtype == torch.float32 for b in finger.buffers())
    out = finger.fk(q)
    assert out.dtype == torch.float32
    torch.testing.assert_close(out.double(), expected, rtol=0, atol=1e-6)
    assert finger.jacobian(q).dtype == torch.float32


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_fast_path_on_cuda_matches_cpu():
    finger = Finger(dtype=torch.float64)
    q = random_q(finger, 100, seed=4)
    expected = finger.fk(q), finger.jacobian(q)
    finger.to("cuda")
    torch.testing.assert_close(finger.fk(q.cuda()).cpu(), expected[0], rtol=0, atol=1e-12)
    torch.testing.assert_close(finger.jacobian(q.cuda()).cpu(), expected[1], rtol=0, atol=1e-12)
