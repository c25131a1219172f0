"""DirectIK's untaped solve: the per-finger early exit (``tol``) and the fused NumPy solve for small CPU batches."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from conftest import babble
from cortex_ik import _fused
from cortex_ik.hand import Hand
from cortex_ik.ik import DirectIK
from cortex_ik.kinematics import Finger

TOY = Path(__file__).parent / "data" / "toy_hand.urdf"


@pytest.fixture(scope="module")
def finger_layer():
    finger = Finger(dtype=torch.float64)
    return DirectIK(finger, babble(finger, n_basis=32, cycles=30))


@pytest.fixture(scope="module")
def shadow_layer():
    hand = Hand(dtype=torch.float64)
    return DirectIK(hand, babble(hand, n_basis=32, cycles=20))


@pytest.fixture(scope="module")
def toy_layer():
    """Two fingers of different joint counts, a mimic joint and base joints: padding and mimic columns."""
    hand = Hand(TOY, ["a_tip", "b_tip"], dtype=torch.float64)
    return DirectIK(hand, babble(hand, n_basis=32, cycles=30))


def frames(layer: DirectIK, n: int, seed: int, radius: float = 0.3) -> torch.Tensor:
    """(n, *C, 3) reachable targets: the tips of postures within ±radius of the layer's start."""
    plant = layer.plant
    gen = torch.Generator().manual_seed(seed)
    start = layer._padded(layer.q0)
    q = plant.clamp(start + (2 * torch.rand(n, *start.shape, generator=gen, dtype=start.dtype) - 1) * radius)
    return plant.fk(q * plant.joint_mask) if hasattr(plant, "joint_mask") else plant.fk(q)


def tip_error(layer: DirectIK, q: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    return (layer.plant.fk(layer._padded(q)) - target).norm(dim=-1)


def solve(layer: DirectIK, target, q0=None, **options):
    """The layer's answer with the given attributes set for the call (then restored)."""
    saved = {k: getattr(layer, k) for k in options}
    try:
        for k, v in options.items():
            setattr(layer, k, v)
        with torch.no_grad():
            return layer(target, q0)
    finally:
        for k, v in saved.items():
            setattr(layer, k, v)


@pytest.mark.parametrize("name", ["finger_layer", "shadow_layer", "toy_layer"])
@pytest.mark.parametrize("tol", [0.0, 1e-8])
def test_fused_solve_equals_the_torch_solve(name, tol, request):
    layer = request.getfixturevalue(name)
    target = frames(layer, 12, seed=1)
    starts = layer.q0 + 0.05 * torch.randn(12, layer.n_joints, generator=torch.Generator().manual_seed(2),
                                           dtype=torch.float64)
    fused = solve(layer, target, starts, fused=True, tol=tol)
    plain = solve(layer, target, starts, fused=False, tol=tol)
    assert fused.shape == plain.shape == (12, layer.n_joints)
    torch.testing.assert_close(fused, plain, rtol=0, atol=1e-12)
    # one frame at a time, unbatched: the same answers
    one = torch.stack([solve(layer, t, s, fused=True, tol=tol) for t, s in zip(target, starts, strict=True)])
    torch.testing.assert_close(one, plain, rtol=0, atol=1e-12)


def test_fused_solve_is_taken_for_small_cpu_batches_only(shadow_layer, monkeypatch):
    calls = []
    original = _fused.FusedSolve.solve

    def spy(self, *args):
        calls.append(args[0].shape[0])
        return original(self, *args)

    monkeypatch.setattr(_fused.FusedSolve, "solve", spy)
    small, large = frames(shadow_layer, 3, seed=3), frames(shadow_layer, _fused.FUSED_MAX_BATCH + 1, seed=3)
    solve(shadow_layer, small)
    solve(shadow_layer, large)
    assert calls == [3]
    shadow_layer(small)  # with autograd: the torch solve, whose graph reaches the network
    assert calls == [3]
    solve(shadow_layer, small, fused=False)
    assert calls == [3]


def test_untaped_solve_stops_per_finger_within_tol_and_matches_the_taped_answer(shadow_layer):
    target = frames(shadow_layer, 64, seed=4)
    taped = shadow_layer(target).detach()  # every step runs
    for fused in (True, False):
        untaped = solve(shadow_layer, target, fused=fused)
        err = tip_error(shadow_layer, untaped, target)
        full = tip_error(shadow_layer, taped, target)
        converged = full <= 1e-9  # where the full run converged, the early exit stopped within tol
        assert bool(converged.float().mean() > 0.9)
        assert float(err[converged].max()) <= shadow_layer.tol
        # the exit only skips steps that move a tip by less than tol: with a small one, the answers nearly agree
        close = solve(shadow_layer, target, fused=fused, tol=1e-8)
        assert float((close - taped).abs().max()) < 1e-5
    # tol = 0 runs every step: the untaped answer is the taped one
    torch.testing.assert_close(solve(shadow_layer, target, tol=0.0), taped, rtol=0, atol=1e-12)


def test_a_finger_that_has_converged_does_not_move(shadow_layer):
    start = shadow_layer.q0
    here = shadow_layer.plant.fk(shadow_layer._padded(start))  # (F, 3): the start's own fingertips
    target = here + 4e-9  # within tol of the start, yet a step would still move these fingers
    target[0] = frames(shadow_layer, 1, seed=5)[0, 0]  # only the first finger has somewhere to go
    for fused in (True, False):
        q = solve(shadow_layer, target, start, fused=fused)
        moved = (shadow_layer._padded(q) - shadow_layer._padded(start)).abs().amax(-1)  # (F,)
        assert float(moved[0]) > 1e-3
        assert float(moved[1:].max()) == 0.0


def test_the_fused_solve_follows_changed_parameters(finger_layer):
    target = frames(finger_layer, 4, seed=6)
    before = solve(finger_layer, target)
    net = finger_layer.net
    saved = net.w.detach().clone()
    try:
        with torch.no_grad():
            net.w.mul_(0.5)  # an in-place change, as an optimiser step makes
        after = solve(finger_layer, target, polish_steps=0)
        torch.testing.assert_close(after, solve(finger_layer, target, polish_steps=0, fused=False),
                                   rtol=0, atol=1e-12)
        assert float((after - before).abs().max()) > 1e-6  # the cached engine was rebuilt
        with torch.no_grad():
            net.w.copy_(saved)
        torch.testing.assert_close(solve(finger_layer, target), before, rtol=0, atol=0)
    finally:
        with torch.no_grad():
            net.w.copy_(saved)


def test_float32_layer_fuses_in_float32(finger_layer):
    layer32 = DirectIK(finger_layer.plant, finger_layer.net, dtype=torch.float32)
    target = frames(finger_layer, 5, seed=7).float()
    fused = solve(layer32, target)
    assert fused.dtype == torch.float32
    torch.testing.assert_close(fused, solve(layer32, target, fused=False), rtol=0, atol=1e-5)


@pytest.mark.parametrize("target, q0, fragment", [
    (torch.zeros(2, 4, 3, dtype=torch.float64), None, "target: expected shape"),
    (torch.full((1, 5, 3), float("nan"), dtype=torch.float64), None, "target"),
    (torch.zeros(1, 5, 3, dtype=torch.float64), torch.zeros(7, dtype=torch.float64), "q0: expected shape"),
    (torch.zeros(1, 5, 3, dtype=torch.float64), torch.full((22,), float("inf"), dtype=torch.float64), "q0"),
])
def test_bad_input_to_the_untaped_solve_is_the_same_one_line_error(shadow_layer, target, q0, fragment):
    for grad in (False, True):
        with torch.set_grad_enabled(grad), pytest.raises(ValueError, match=fragment) as info:
            shadow_layer(target, q0)
        assert "\n" not in str(info.value)


@pytest.mark.parametrize("tol", [-1e-8, float("nan"), "1e-8", True])
def test_tol_must_be_a_non_negative_number(finger_layer, tol):
    with pytest.raises(ValueError, match="tol: expected a finite non-negative number"):
        DirectIK(finger_layer.plant, finger_layer.net, tol=tol)


@pytest.mark.parametrize("fused", [True, False])
def test_a_warm_start_within_handoff_skips_the_network_and_still_converges(shadow_layer, fused, monkeypatch):
    """A stream's frame (the last answer a fraction of a millimetre away) goes straight to the exact steps."""
    calls = []
    net = shadow_layer.net
    original_net = type(net).forward

    def counting_net(self, q):
        calls.append("net")
        return original_net(self, q)

    original_gain = _fused.FusedSolve.gain

    def counting_gain(self, q):
        calls.append("gain")
        return original_gain(self, q)

    monkeypatch.setattr(type(net), "forward", counting_net)
    monkeypatch.setattr(_fused.FusedSolve, "gain", counting_gain)
    start = shadow_layer.q0
    near = shadow_layer.plant.fk(shadow_layer._padded(start + 0.004))[None]  # tips a fraction of a mm off
    gap = (near[0] - shadow_layer.plant.fk(shadow_layer._padded(start))).norm(dim=-1)
    assert float(gap.max()) < shadow_layer.handoff and float(gap.min()) > 1e-5
    q = solve(shadow_layer, near, start, fused=fused)
    assert calls == []
    assert float(tip_error(shadow_layer, q, near).max()) <= shadow_layer.tol
    # with one polish step, or handoff = 0, the DIRECT steps run
    solve(shadow_layer, near, start, fused=fused, polish_steps=1)
    assert len(calls) == shadow_layer.solve_steps
    calls.clear()
    solve(shadow_layer, near, start, fused=fused, handoff=0.0)
    assert len(calls) == shadow_layer.solve_steps


def test_a_stream_of_frames_stays_within_tol(shadow_layer):
    """Frame by frame along a smooth path, each solve warm-started from the last: every fingertip within tol."""
    plant = shadow_layer.plant
    start = shadow_layer._padded(shadow_layer.q0)
    gen = torch.Generator().manual_seed(8)
    keys = plant.clamp(start + (2 * torch.rand(3, *start.shape, generator=gen, dtype=start.dtype) - 1) * 0.3)
    s = torch.linspace(0, 2, 120, dtype=start.dtype)
    i = s.floor().long().clamp(max=1)
    w = (s - i)[:, None, None]
    path = plant.fk((keys[i] * (1 - w) + keys[i + 1] * w) * plant.joint_mask)  # (120, F, 3)
    q = shadow_layer.q0
    worst = 0.0
    with torch.no_grad():
        for frame in path:
            q = shadow_layer(frame, q0=q)
            worst = max(worst, float(tip_error(shadow_layer, q, frame).max()))
    assert worst <= shadow_layer.tol


def test_finished_frames_are_set_aside_without_changing_any_answer(shadow_layer, monkeypatch):
    """A large batch (the torch solve) in which most frames finish early: the rest iterate alone, same answers."""
    import cortex_ik.ik as ik

    shrunk = []
    original = ik._shrink

    def spy(left, out, rows, q, *tensors):
        result = original(left, out, rows, q, *tensors)
        if result is not None and result[2].shape[0] < q.shape[0]:
            shrunk.append(result[2].shape[0])
        return result

    monkeypatch.setattr(ik, "_shrink", spy)
    n = 2 * _fused.FUSED_MAX_BATCH + 8
    start = shadow_layer.q0
    target = shadow_layer.plant.fk(shadow_layer._padded(start)).expand(n, -1, -1).clone()  # solved at the start
    far = frames(shadow_layer, n, seed=9)
    target[::5] = far[::5]  # every fifth frame has somewhere to go
    target[1::5, 0] = far[1::5, 0] + 0.0005  # and one finger of some others, just within handoff
    together = solve(shadow_layer, target)
    assert shrunk, "no frame was set aside"
    one_by_one = torch.stack([solve(shadow_layer, t) for t in target])  # B = 1: the fused solve
    torch.testing.assert_close(together, one_by_one, rtol=0, atol=1e-12)
    torch.testing.assert_close(together[2::5], start.expand(len(target[2::5]), -1), rtol=0, atol=0)


def test_the_last_fingers_polished_one_by_one_give_the_batched_answer(shadow_layer, monkeypatch):
    import cortex_ik.ik as ik

    target = frames(shadow_layer, 3 * _fused.FUSED_MAX_BATCH, seed=10, radius=0.6)
    calls = []
    original = DirectIK._stragglers

    def spy(self, *args):
        calls.append(args[-2])
        return original(self, *args)

    monkeypatch.setattr(DirectIK, "_stragglers", spy)
    by_finger = solve(shadow_layer, target, polish_steps=8)
    assert calls, "the stragglers were never polished finger by finger"
    monkeypatch.setattr(ik, "STRAGGLER_SHARE", 2.0)  # never: every step on every frame that has a finger left
    batched = solve(shadow_layer, target, polish_steps=8)
    assert len(calls) == 1
    torch.testing.assert_close(by_finger, batched, rtol=0, atol=1e-12)


def test_a_one_tip_hand_takes_finger_shaped_targets_with_the_general_paths_shapes():
    """A one-finger checkpoint is a one-tip hand: (B, 3) and (3,) targets give (B, n) and (n,) on both paths."""
    one_tip = Hand(TOY, ["a_tip"], dtype=torch.float64)
    layer = DirectIK(one_tip, babble(one_tip, n_basis=32, cycles=10))
    target = frames(layer, 3, seed=11)[:, 0]  # (3, 3): finger-shaped
    for t in (target[:1], target, target[0]):
        fused, plain = solve(layer, t, fused=True), solve(layer, t, fused=False)
        assert fused.shape == plain.shape == (*t.shape[:-1], layer.n_joints)
        torch.testing.assert_close(fused, plain, rtol=0, atol=1e-12)


@pytest.mark.parametrize("mode", ["solve", "movement"])
def test_an_empty_batch_gives_an_empty_answer(shadow_layer, mode):
    empty = torch.zeros(0, shadow_layer.plant.n_fingers, 3, dtype=torch.float64)
    for grad in (False, True):
        with torch.set_grad_enabled(grad):
            q = shadow_layer(empty, mode=mode)
        assert q.shape == (0, shadow_layer.n_joints) and q.dtype == torch.float64


@pytest.mark.parametrize("name", ["finger_layer", "shadow_layer", "toy_layer"])
def test_the_curvature_bound_holds_for_any_posture_and_move(name, request):
    """‖p(q + d) − p(q) − J d‖ ≤ ½ (Σ w |d|)² (ChainGeometry.curvature), mimic and padded joints included, for moves
    from tiny to a radian; and it is not vacuous: within 20× of the worst case found."""
    plant = request.getfixturevalue(name).plant
    gen = torch.Generator().manual_seed(4)
    lo, hi = plant.lower, plant.upper
    shape = (2000, *lo.shape)
    q = lo + (hi - lo) * torch.rand(shape, generator=gen, dtype=lo.dtype)
    scale = 10.0 ** (-4 * torch.rand(shape[0], *([1] * lo.ndim), generator=gen, dtype=lo.dtype))
    d = (2 * torch.rand(shape, generator=gen, dtype=lo.dtype) - 1) * scale
    mask = getattr(plant, "joint_mask", None)
    if mask is not None:
        q, d = q * mask, d * mask
    x, jac = plant._fk_and_jacobian(q)
    rest = (plant._fk(q + d) - x - (jac @ d[..., None])[..., 0]).norm(dim=-1)
    weight = plant.geometry.curvature()
    bound = 0.5 * (d.abs() * (weight if mask is not None else weight[0])).sum(-1).square()
    assert bool((rest <= bound * (1 + 1e-9) + 1e-15).all())
    assert float((rest / bound).max()) > 0.05


def test_a_step_that_provably_converged_skips_its_tip_test_and_changes_no_answer(shadow_layer, monkeypatch):
    """The torch solve ends a frame whose every finger the last Gauss–Newton step put within tol/2 by the bound,
    without evaluating it again: fewer Jacobians, bit for bit the same answers as testing every tip."""
    import cortex_ik.ik as ik

    target = frames(shadow_layer, 4 * _fused.FUSED_MAX_BATCH, seed=12, radius=0.1)
    rows = []
    original = Hand._fk_and_jacobian

    def count(self, q):
        rows.append(q.shape[0])
        return original(self, q)

    monkeypatch.setattr(Hand, "_fk_and_jacobian", count)
    bounded = solve(shadow_layer, target, polish_steps=6)
    with_bound = sum(rows)
    rows.clear()
    monkeypatch.setattr(ik, "_settled", lambda *args: None)  # test every tip, as before the bound
    tested = solve(shadow_layer, target, polish_steps=6)
    assert with_bound < sum(rows)
    torch.testing.assert_close(bounded, tested, rtol=0, atol=0)
    assert bool((tip_error(shadow_layer, bounded, target) <= shadow_layer.tol).all())


ROBOTS = Path(__file__).resolve().parents[1] / "robots"


HANDS = {
    "shadow": (ROBOTS / "shadow_hand.urdf", None),
    "leap": (ROBOTS / "makers" / "leap_right.urdf", "index_tip_head,middle_tip_head,ring_tip_head,thumb_tip_head"),
    "allegro": (ROBOTS / "makers" / "allegro_right.urdf", "link_3.0_tip,link_7.0_tip,link_11.0_tip,link_15.0_tip"),
    "inspire": (ROBOTS / "makers" / "inspire_right.urdf", "thumb_tip,index_tip,middle_tip,ring_tip,pinky_tip"),
    "toy": (TOY, "a_tip,b_tip"),
}


@pytest.mark.parametrize("name", sorted(HANDS))
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_fused_kinematics_equal_the_chain_geometry(name, dtype):
    """The fused solve's homogeneous tip and Jacobian are ChainGeometry's, on every shipped hand (rotated link
    offsets, padded chains of different lengths, mimic joints), over the whole joint box."""
    from cortex_ik.direct import DirectNet

    hand = Hand(HANDS[name][0], HANDS[name][1], dtype=dtype)
    net = DirectNet(hand.lower, hand.upper, joint_mask=hand.joint_mask, n_basis=4, shared_context=True,
                    generator=torch.Generator().manual_seed(0), dtype=dtype)
    engine = _fused.FusedSolve(hand, net, step_size=1.0, damping=1e-4)
    u = torch.rand(7, *hand.lower.shape, generator=torch.Generator().manual_seed(1), dtype=dtype)
    q = (hand.lower + u * (hand.upper - hand.lower)) * hand.joint_mask  # (7, F, W)
    x, jac = hand._fk_and_jacobian(q)
    x_np, jac_np = engine.tip_and_jacobian(q.numpy())
    atol = 1e-12 if dtype == torch.float64 else 2e-6
    assert x_np.dtype == jac_np.dtype == q.numpy().dtype
    torch.testing.assert_close(torch.from_numpy(x_np), x, rtol=0, atol=atol)
    torch.testing.assert_close(torch.from_numpy(jac_np), jac, rtol=0, atol=atol)
    torch.testing.assert_close(torch.from_numpy(engine.tip(q.numpy())), x, rtol=0, atol=atol)
    # and the Jacobian is the tip's derivative (central differences of the fused tip, float64 only)
    if dtype == torch.float64:
        h = 1e-6
        for j in range(hand.width):
            step = torch.zeros_like(q)
            step[..., j] = h
            fd = (engine.tip((q + step).numpy()) - engine.tip((q - step).numpy())) / (2 * h)
            torch.testing.assert_close(torch.from_numpy(fd), jac[..., j] * (hand.joint_mask[..., j, None] > 0),
                                       rtol=0, atol=1e-8)
