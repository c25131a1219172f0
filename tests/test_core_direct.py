"""DirectNet: equations (3)-(4), shapes, dtypes, gradients, batching, the linear-in-(w, z) layout."""

from __future__ import annotations

import pytest
import torch

from conftest import random_q
from cortex_ik.direct import DirectNet


def make_net(finger, *, shared, k=6, dtype=torch.float64, seed=0):
    g = torch.Generator().manual_seed(seed)
    net = DirectNet(finger.lower, finger.upper, n_basis=k, shared_context=shared, generator=g, dtype=dtype)
    with torch.no_grad():  # non-trivial weights and per-(i, j) centres
        net.w.normal_(generator=g)
        net.z.normal_(generator=g)
        net.mu.add_(0.05 * torch.randn(net.mu.shape, generator=g, dtype=dtype))
    return net


def reference_g(net, q):
    """Equations (3)-(4) written out with loops, for one configuration q (n,)."""
    n, s, k = net.n_joints, net.n_space, net.n_basis
    out = torch.zeros(n, s, dtype=q.dtype)
    for i in range(n):
        for j in range(s):
            mu = net.mu if net.shared_context else net.mu[i, j]
            sig = net.sigma if net.shared_context else net.sigma[i, j]
            c = (q - mu) / sig  # (K, n)
            a = torch.exp(-0.5 * (c**2).sum(-1))  # (K,)
            out[i, j] = sum(a[kk] / a.sum() * (net.w[i, j, kk] + (c[kk] * net.z[i, j, kk]).sum()) for kk in range(k))
    return out


@pytest.mark.parametrize("shared", [True, False])
def test_forward_is_equation_3(finger64, shared):
    net = make_net(finger64, shared=shared)
    q = random_q(finger64, 3, seed=4)
    with torch.no_grad():
        g = net(q)
        for b in range(3):
            torch.testing.assert_close(g[b], reference_g(net, q[b]), atol=1e-12, rtol=1e-10)


@pytest.mark.parametrize("shared", [True, False])
@pytest.mark.parametrize("shape", [(4,), (5, 4), (2, 3, 4)])
def test_shapes(finger64, shared, shape):
    net = make_net(finger64, shared=shared)
    assert net(torch.zeros(shape, dtype=torch.float64)).shape == (*shape[:-1], 4, 3)


@pytest.mark.parametrize("shared", [True, False])
def test_batched_equals_per_item(finger64, shared):
    net = make_net(finger64, shared=shared)
    q = random_q(finger64, 6, seed=5)
    with torch.no_grad():
        torch.testing.assert_close(net(q), torch.stack([net(qi) for qi in q]))


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_dtype_contract(finger64, dtype):
    net = make_net(finger64, shared=True, dtype=dtype)
    assert net(torch.zeros(2, 4, dtype=torch.float64)).dtype == dtype
    assert net.double()(torch.zeros(2, 4)).dtype == torch.float64


@pytest.mark.parametrize("shared", [True, False])
def test_gradcheck_wrt_input_and_parameters(finger64, shared):
    net = make_net(finger64, shared=shared, k=3)
    q = random_q(finger64, 2, seed=6).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda x: net(x), (q,))
    names = ["mu", "raw_sigma", "w", "z"]
    params = [getattr(net, n).detach().clone().requires_grad_(True) for n in names]

    def f(*ps):
        return torch.func.functional_call(net, dict(zip(names, ps, strict=True)), (q.detach(),))

    assert torch.autograd.gradcheck(f, tuple(params))


def test_sigma_is_positive_and_settable(finger64):
    net = make_net(finger64, shared=True)
    with torch.no_grad():
        net.raw_sigma.fill_(-50.0)
    assert bool((net.sigma > 0).all())
    net.sigma = torch.full_like(net.mu, 0.3)
    torch.testing.assert_close(net.sigma, torch.full_like(net.mu, 0.3))
    with pytest.raises(ValueError, match="sigma"):
        net.sigma = torch.zeros_like(net.mu)


def test_activations_stay_finite_far_from_every_centre(finger64):
    net = make_net(finger64, shared=True)
    g = net(torch.full((4,), 1e3, dtype=torch.float64))
    assert bool(torch.isfinite(g).all())


def test_fresh_networks_predict_zero_and_centres_lie_inside_the_limits(finger64):
    for shared in (True, False):
        net = DirectNet(finger64.lower, finger64.upper, n_basis=16, shared_context=shared, dtype=torch.float64)
        assert net(torch.zeros(4, dtype=torch.float64)).abs().max() == 0
        assert bool((net.mu >= finger64.lower).all() and (net.mu <= finger64.upper).all())


def test_fresh_shared_and_per_pair_networks_share_centres(finger64):
    a = DirectNet(finger64.lower, finger64.upper, n_basis=8, generator=torch.Generator().manual_seed(1),
                  dtype=torch.float64)
    b = DirectNet(finger64.lower, finger64.upper, n_basis=8, shared_context=False,
                  generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    torch.testing.assert_close(b.mu[2, 1], a.mu)


@pytest.mark.parametrize("shared", [True, False])
def test_features_reproduce_g_dx(finger64, shared):
    net = make_net(finger64, shared=shared)
    q = random_q(finger64, 5, seed=7)
    dx = torch.randn(5, 3, dtype=torch.float64)
    with torch.no_grad():
        feats = net.features(q, dx)
        pred = (feats * net.linear_parameters()).sum(-1)  # (5, n)
        torch.testing.assert_close(pred, (net(q) @ dx[..., None])[..., 0])
        theta = net.linear_parameters().clone()
        net.set_linear_parameters(torch.zeros_like(theta))
        assert net.w.abs().max() == 0
        net.set_linear_parameters(theta)
        torch.testing.assert_close(net.linear_parameters(), theta)


def test_bad_arguments(finger64):
    with pytest.raises(ValueError, match="n_basis"):
        DirectNet(finger64.lower, finger64.upper, n_basis=0)
    with pytest.raises(ValueError, match="lower, upper"):
        DirectNet(finger64.upper, finger64.lower)
    net = make_net(finger64, shared=True)
    with pytest.raises(ValueError, match=r"q: expected shape \(\.\.\., 4\)"):
        net(torch.zeros(3, dtype=torch.float64))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_matches_cpu(finger64):
    net = make_net(finger64, shared=False)
    q = random_q(finger64, 4, seed=8)
    with torch.no_grad():
        torch.testing.assert_close(net.cuda()(q.cuda()).cpu(), net.cpu()(q))
