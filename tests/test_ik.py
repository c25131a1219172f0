"""DirectIK: the trained DIRECT network as a batched, differentiable IK layer."""

from __future__ import annotations

import pytest
import torch
from torch.func import functional_call

from conftest import babble, load_script
from cortex_ik import protocol
from cortex_ik.direct import DirectNet
from cortex_ik.ik import DirectIK
from cortex_ik.kinematics import Finger
from cortex_ik.reach import DirectController, reach

CUDA = torch.cuda.is_available()


@pytest.fixture(scope="module")
def model(finger64):
    return finger64, babble(finger64)


@pytest.fixture(scope="module")
def small_model(finger64):
    """A small float64 model for gradcheck."""
    return finger64, babble(finger64, n_basis=8, cycles=10, seed=1)


def near_start(finger: Finger, n: int, *, radius: float = 0.3, seed: int = 0, interior: bool = False):
    """(n, 3) reachable targets: FK of postures within ±radius rad of q0 (kept 0.1 rad off the limits if interior)."""
    gen = torch.Generator().manual_seed(seed)
    q0 = protocol.start_posture(dtype=finger.lower.dtype)
    q = q0 + (2 * torch.rand(n, finger.n_joints, generator=gen, dtype=q0.dtype) - 1) * radius
    q = torch.maximum(torch.minimum(q, finger.upper - 0.1), finger.lower + 0.1) if interior else finger.clamp(q)
    return finger.fk(q)


def error_mm(finger, q, target):
    return (finger.fk(q) - target).norm(dim=-1) * 1000.0


# ---------------------------------------------------------------------------------------------------------------
def test_factored_forward_equals_equation_3_values_and_gradients(model):
    finger, net = model
    gen = torch.Generator().manual_seed(3)
    q = (finger.lower + torch.rand(200, 4, generator=gen, dtype=torch.float64) * (finger.upper - finger.lower))
    q.requires_grad_(True)
    fast, ref = net(q), net._g_direct(q)  # 200 rows: forward takes the factored form
    torch.testing.assert_close(fast, ref, rtol=1e-11, atol=1e-11)
    weights = torch.randn_like(ref)
    g_fast = torch.autograd.grad((fast * weights).sum(), [q, *net.parameters()])
    g_ref = torch.autograd.grad((ref * weights).sum(), [q, *net.parameters()])
    for a, b in zip(g_fast, g_ref, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-9)


def test_large_batches_equal_small_batches(model, finger64):
    finger, net = model
    q = finger.lower + torch.rand(130, 4, generator=torch.Generator().manual_seed(4), dtype=torch.float64) * (
        finger.upper - finger.lower)
    with torch.no_grad():
        torch.testing.assert_close(net(q), torch.cat([net(q[:50]), net(q[50:100]), net(q[100:])]))
        torch.testing.assert_close(net(q.reshape(13, 10, 4)), net(q).reshape(13, 10, 4, 3))
    per_pair = babble(finger64, n_basis=8, cycles=3, shared=False)
    with torch.no_grad():
        torch.testing.assert_close(per_pair(q), per_pair._g_direct(q), rtol=0, atol=0)


def test_solve_mode_reaches_targets_near_the_start_within_a_hundredth_of_a_millimetre(model):
    finger, net = model
    layer = DirectIK(finger, net)
    targets = torch.cat([protocol.targets(finger.fk(layer.q0)), near_start(finger, 1000)])
    with torch.no_grad():
        q = layer(targets)
    err = error_mm(finger, q, targets)
    assert (err[:18] <= 0.01).all(), err[:18]
    assert float((err <= 0.01).double().mean()) >= 0.99
    assert bool(((q >= finger.lower) & (q <= finger.upper)).all())


def test_polish_steps_make_a_more_exact_hybrid(model):
    finger, net = model
    targets = near_start(finger, 300, seed=4)
    with torch.no_grad():
        pure = error_mm(finger, DirectIK(finger, net, solve_steps=4, polish_steps=0)(targets), targets)
        hybrid = error_mm(finger, DirectIK(finger, net, solve_steps=4, polish_steps=2, tol=0.0)(targets), targets)
    assert float(hybrid.median()) < 1e-6 < float(pure.median())


def test_movement_mode_equals_the_reaching_loop(model):
    finger, net = model
    q0 = protocol.start_posture(dtype=torch.float64)
    targets = protocol.targets(finger.fk(q0))
    expected = reach(finger, DirectController(net), targets, q0).final_q
    for early_exit in (True, False):
        with torch.no_grad():
            q = DirectIK(finger, net, mode="movement", early_exit=early_exit)(targets)
        torch.testing.assert_close(q, expected, rtol=0, atol=1e-12)
    with torch.no_grad():  # the per-call override picks the same loop
        torch.testing.assert_close(DirectIK(finger, net)(targets, mode="movement"), expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("batch", [1, 7, 100])
def test_batched_equals_stacked_single_targets(model, batch):
    finger, net = model
    layer = DirectIK(finger, net)
    targets = near_start(finger, batch, seed=batch)
    starts = finger.clamp(layer.q0 + 0.05 * torch.randn(batch, 4, generator=torch.Generator().manual_seed(1),
                                                        dtype=torch.float64))
    with torch.no_grad():
        together = layer(targets, starts)
        one_by_one = torch.stack([layer(t[None], s[None])[0] for t, s in zip(targets, starts, strict=True)])
        single = layer(targets[0])
    torch.testing.assert_close(together, one_by_one, rtol=1e-10, atol=1e-12)
    assert single.shape == (4,)


def test_hundred_thousand_targets_in_one_call(model):
    finger, net = model
    targets = near_start(finger, 100_000, radius=0.2, seed=5)
    with torch.no_grad():
        q = DirectIK(finger, net, solve_steps=10)(targets)
    assert q.shape == (100_000, 4)
    assert float((error_mm(finger, q, targets) <= 0.01).double().mean()) >= 0.99


def test_gradcheck_wrt_target_and_network_parameters(small_model):
    finger, net = small_model
    layer = DirectIK(finger, net, solve_steps=3, polish_steps=1)
    targets = near_start(finger, 2, seed=6, interior=True).requires_grad_(True)
    assert torch.autograd.gradcheck(layer, (targets,), eps=1e-6, atol=1e-5, rtol=1e-4)

    names = ["net.w", "net.z", "net.mu", "net.raw_sigma"]
    params = tuple(dict(layer.named_parameters())[n].detach().clone().requires_grad_(True) for n in names)
    x = targets.detach()

    def of_params(*p):
        return functional_call(layer, dict(zip(names, p, strict=True)), (x,))

    assert torch.autograd.gradcheck(of_params, params, eps=1e-6, atol=1e-5, rtol=1e-4)


def test_gradcheck_movement_mode(small_model):
    finger, net = small_model
    layer = DirectIK(finger, net, mode="movement", max_duration=0.1, min_duration=0.05, g0=40.0)
    targets = near_start(finger, 2, radius=0.05, seed=7, interior=True).requires_grad_(True)
    assert torch.autograd.gradcheck(layer, (targets,), eps=1e-6, atol=1e-5, rtol=1e-4)


def dq_dx(layer, targets):
    x = targets.clone().requires_grad_(True)
    q = layer(x)
    cols = [torch.autograd.grad(q[:, i].sum(), x, retain_graph=True)[0] for i in range(q.shape[1])]
    return q.detach(), torch.stack(cols, 1)  # (B, n, 3)


@pytest.mark.parametrize(
    ("options", "median_tol", "max_tol"),
    [({"solve_steps": 12, "polish_steps": 0}, 1e-6, 1e-2), ({"solve_steps": 12, "polish_steps": 1}, 1e-9, 1e-6),
     ({"solve_steps": 12, "polish_steps": 0, "gradient": "implicit"}, 1e-9, 1e-3), ({}, 1e-9, 1e-6)],
)
def test_fingertip_jacobian_times_dq_dx_is_identity_for_interior_targets(model, options, median_tol, max_tol):
    # Unrolled pure DIRECT: J ∂q/∂x = I − (I − JG)^N, so it is I up to the contraction left after N steps;
    # a final Gauss–Newton step, or the implicit gradient, makes it I at the solution (the implicit one is taken
    # at the unpolished q*, so a target the 12 steps left short of convergence keeps a small residual). The default
    # layer (4 DIRECT steps, then 2 Gauss–Newton steps) ends on an exact step too.
    finger, net = model
    layer = DirectIK(finger, net, **options)
    q, grad = dq_dx(layer, near_start(finger, 64, seed=8, interior=True))
    residual = (finger.jacobian(q) @ grad - torch.eye(3, dtype=torch.float64)).norm(dim=(-2, -1))  # (B,)
    assert float(residual.median()) < median_tol
    assert float(residual.max()) < max_tol


def test_unrolled_gradient_matches_finite_differences_where_implicit_does_not(model):
    finger, net = model
    targets = near_start(finger, 16, seed=9, interior=True)
    eye = torch.eye(3, dtype=torch.float64)
    results = {}
    for gradient in ("unrolled", "implicit"):
        layer = DirectIK(finger, net, gradient=gradient, tol=0.0)  # no early exit: FD of the differentiated function
        _, grad = dq_dx(layer, targets)
        with torch.no_grad():
            fd = torch.stack([(layer(targets + 1e-7 * e) - layer(targets - 1e-7 * e)) / 2e-7 for e in eye], -1)
        results[gradient] = float(((grad - fd).norm(dim=(-2, -1)) / fd.norm(dim=(-2, -1))).max())
    assert results["unrolled"] < 1e-6
    assert results["implicit"] > 1e-3  # it picks its own direction along the 1-D solution curve


def test_implicit_gradient_does_not_train_the_network(model):
    finger, net = model
    targets = near_start(finger, 32, seed=10)
    norms = {}
    for gradient in ("unrolled", "implicit"):
        q = DirectIK(finger, net, gradient=gradient)(targets)
        grads = torch.autograd.grad(q.square().sum(), [net.w, net.z])
        norms[gradient] = float(sum(g.norm() for g in grads))
    assert norms["implicit"] < 1e-3 * norms["unrolled"]


def test_state_dict_round_trip(model, finger64):
    finger, net = model
    layer = DirectIK(finger, net, q0=protocol.start_posture() + 0.01)
    state = layer.state_dict()
    assert {"q0", "net.w", "net.z", "net.mu", "net.raw_sigma", "plant.lower", "plant.upper"} <= set(state)
    fresh_net = DirectNet(finger64.lower, finger64.upper, generator=torch.Generator().manual_seed(9),
                          dtype=torch.float64)
    other = DirectIK(Finger(dtype=torch.float64), fresh_net)
    other.load_state_dict(state)
    targets = near_start(finger, 20, seed=11)
    with torch.no_grad():
        torch.testing.assert_close(other(targets), layer(targets), rtol=0, atol=0)
    torch.testing.assert_close(other.q0, layer.q0)


def test_to_float32_moves_everything_and_stays_accurate(finger64):
    finger = Finger(dtype=torch.float64)
    layer64 = DirectIK(finger, babble(finger, cycles=20))
    targets = near_start(finger64, 50, seed=12)
    with torch.no_grad():
        q64 = layer64(targets)
        layer32 = layer64.to(torch.float32)
        q32 = layer32(targets)
    assert q32.dtype == torch.float32 and layer32.q0.dtype == torch.float32
    assert layer32.finger.lower.dtype == torch.float32 and layer32.net.w.dtype == torch.float32
    torch.testing.assert_close(q32.double(), q64, rtol=0, atol=1e-3)
    assert float(error_mm(layer32.finger, q32, targets.float()).median()) < 0.01


def test_from_checkpoint_rebuilds_the_trained_layer(tmp_path):
    from cortex_ik.checkpoint import save_checkpoint
    from cortex_ik.training import BabbleConfig, Trainer

    trainer = Trainer(BabbleConfig(movements=300, eval_points=1))
    trainer.run()
    path = tmp_path / "checkpoint.pt"
    save_checkpoint(path, trainer)
    layer = DirectIK.from_checkpoint(path, mode="movement")
    assert layer.mode == "movement"
    direct = DirectIK(trainer.hand, trainer.net, mode="movement")
    targets = protocol.targets(trainer.finger.fk(layer.q0))
    with torch.no_grad():
        torch.testing.assert_close(layer(targets), direct(targets), rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="checkpoint"):
        DirectIK.from_checkpoint(tmp_path / "missing.pt")


def test_torch_compile_smoke(model):
    finger, net = model
    layer = DirectIK(finger, net, solve_steps=3)
    targets = near_start(finger, 8, seed=13)
    # aot_eager traces the whole forward (Dynamo + AOTAutograd, fullgraph) without a C++ toolchain; inductor
    # also compiles (checked by hand: equal to 2e-16) but takes ~40 s on two cores.
    compiled = torch.compile(layer, backend="aot_eager", fullgraph=True)
    x = targets.clone().requires_grad_(True)
    q = compiled(x)
    torch.testing.assert_close(q, layer(targets), rtol=0, atol=1e-12)
    (grad,) = torch.autograd.grad(q.sum(), x)
    assert torch.isfinite(grad).all()


def test_unreachable_targets_come_back_finite_inside_the_limits(model):
    finger, net = model
    far = torch.tensor([[0.033, 0.0, 0.30], [0.5, 0.5, 0.5]], dtype=torch.float64)
    for mode in ("solve", "movement"):
        with torch.no_grad():
            q = DirectIK(finger, net, mode=mode)(far)
        assert torch.isfinite(q).all()
        assert bool(((q >= finger.lower) & (q <= finger.upper)).all())


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"mode": "fast"}, "mode"), ({"gradient": "magic"}, "gradient"), ({"solve_steps": -1}, "solve_steps"),
     ({"step_size": 0.0}, "step_size"), ({"q0": [0.0, 0.1]}, "q0")],
)
def test_bad_options_raise_value_error_naming_them(model, kwargs, name):
    finger, net = model
    with pytest.raises(ValueError, match=name):
        DirectIK(finger, net, **kwargs)


@pytest.mark.parametrize(
    ("target", "q0", "name"),
    [(torch.zeros(2, 4), None, "target"), (torch.zeros(2, 2, 3), None, "target"),
     (torch.tensor([[0.0, float("nan"), 0.1]]), None, "target"), (torch.zeros(2, 3), torch.zeros(3, 4), "q0"),
     (torch.zeros(1, 3), torch.tensor([0.0, float("inf"), 0.0, 0.0]), "q0"), ("abc", None, "target")],
)
def test_bad_inputs_raise_value_error_naming_the_argument(model, target, q0, name):
    finger, net = model
    with pytest.raises(ValueError, match=name):
        DirectIK(finger, net)(target, q0)
    with pytest.raises(ValueError, match="mode"):
        DirectIK(finger, net)(torch.zeros(1, 3), mode="fast")


@pytest.mark.skipif(not CUDA, reason="needs a CUDA GPU")
def test_cuda_matches_cpu(model):
    finger, net = model
    layer = DirectIK(finger, net)
    targets = near_start(finger, 64, seed=14)
    with torch.no_grad():
        expected = layer(targets)
        q = layer.to("cuda")(targets.cuda())
    assert q.device.type == "cuda"
    torch.testing.assert_close(q.cpu(), expected, rtol=0, atol=1e-9)
    layer.to("cpu")


def test_example_learns_targets_from_a_joint_space_loss_through_the_layer():
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "examples" / "command_to_target.py"
    example = load_script(path, "command_to_target")
    layer = example.quick_layer(movements=1500)
    history = example.train(layer, steps=60, batch=32, lr=1e-2, log_every=20, verbose=False)
    assert history["target_error_mm"][-1] < 0.5 * history["target_error_mm"][0]
    assert min(history["loss"][-10:]) < 0.1 * history["loss"][0]
    assert all(v > 0 and v == v for v in history["grad_norms"].values())  # reaches both networks
