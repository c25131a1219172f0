"""Property-based tests: over random finite configurations, targets and batch shapes every public function
returns finite numbers of the documented shape, or raises ``ValueError`` — never NaN, never another error."""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from cortex_ik import protocol
from cortex_ik._validate import read_csv_columns
from cortex_ik.babbling import Babbler, GradientLearner, LeastSquaresLearner
from cortex_ik.direct import DirectNet
from cortex_ik.kinematics import Finger
from cortex_ik.reach import DirectController, DLSController, PinvController, reach
from cortex_ik.training import BabbleConfig

SETTINGS = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
FINGER = Finger(dtype=torch.float64)
FINGER32 = Finger(dtype=torch.float32)

batch_shapes = st.lists(st.integers(1, 4), min_size=0, max_size=3).map(tuple)
finite = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
bad_values = st.sampled_from([float("nan"), float("inf"), -float("inf")])


def tensor_of(shape, values, dtype=torch.float64):
    n = math.prod(shape)
    return st.lists(values, min_size=n, max_size=n).map(lambda v: torch.tensor(v, dtype=dtype).reshape(shape))


def all_finite(*tensors) -> bool:
    return all(bool(torch.isfinite(t).all()) for t in tensors)


@SETTINGS
@given(data=st.data(), shape=batch_shapes, dtype=st.sampled_from([torch.float32, torch.float64]))
def test_fk_and_jacobian_are_finite_with_the_right_shape(data, shape, dtype):
    q = data.draw(tensor_of((*shape, 4), finite, dtype))
    finger = FINGER if dtype == torch.float64 else FINGER32
    tip, jac = finger.fk(q), finger.jacobian(q)
    assert tip.shape == (*shape, 3) and jac.shape == (*shape, 3, 4)
    assert tip.dtype == dtype and all_finite(tip, jac)


@SETTINGS
@given(data=st.data(), shape=batch_shapes, bad=bad_values)
def test_fk_refuses_non_finite_joint_angles(data, shape, bad):
    q = data.draw(tensor_of((*shape, 4), finite))
    flat = q.reshape(-1)
    flat[data.draw(st.integers(0, flat.numel() - 1))] = bad
    with pytest.raises(ValueError, match="q: expected finite values"):
        FINGER.fk(flat.reshape(q.shape))


@SETTINGS
@given(shape=st.lists(st.integers(0, 5), min_size=0, max_size=3).map(tuple))
def test_fk_wrong_last_dimension_is_a_value_error(shape):
    assume(not shape or shape[-1] != 4)
    with pytest.raises(ValueError, match=r"q: expected shape \(\.\.\., 4\)"):
        FINGER.fk(torch.zeros(shape, dtype=torch.float64))


@st.composite
def random_nets(draw):
    """A DirectNet with random (finite) parameters, not only the zero-initialised one."""
    shared = draw(st.booleans())
    k = draw(st.integers(1, 8))
    width = draw(st.floats(0.05, 5.0))
    seed = draw(st.integers(0, 2**31 - 1))
    dtype = draw(st.sampled_from([torch.float32, torch.float64]))
    net = DirectNet(FINGER.lower, FINGER.upper, n_basis=k, shared_context=shared, width=width,
                    generator=torch.Generator().manual_seed(seed), dtype=dtype)
    g = torch.Generator().manual_seed(seed + 1)
    scale = draw(st.floats(0.0, 100.0))
    with torch.no_grad():
        for p in (net.w, net.z):
            p.copy_(scale * torch.randn(p.shape, generator=g, dtype=torch.float64))
        net.mu.add_(torch.randn(net.mu.shape, generator=g, dtype=torch.float64))
        net.raw_sigma.copy_(draw(st.floats(-20.0, 5.0)) + torch.randn(net.mu.shape, generator=g, dtype=torch.float64))
    return net


@SETTINGS
@given(net=random_nets(), data=st.data(), shape=batch_shapes)
def test_direct_net_is_finite_with_the_right_shape(net, data, shape):
    q = data.draw(tensor_of((*shape, 4), st.floats(-50.0, 50.0)))
    g = net(q)
    assert g.shape == (*shape, 4, 3) and g.dtype == net.w.dtype and all_finite(g)


@SETTINGS
@given(n_basis=st.one_of(st.integers(-3, 3), st.floats(allow_nan=True), st.text(max_size=2), st.none()),
       width=st.one_of(st.floats(allow_nan=True), st.integers(-2, 2), st.booleans()))
def test_direct_net_options_are_valid_or_value_errors(n_basis, width):
    try:
        net = DirectNet(FINGER.lower, FINGER.upper, n_basis=n_basis, width=width)
    except ValueError:
        return
    assert all_finite(net.mu, net.sigma) and net(torch.zeros(4, dtype=net.w.dtype)).shape == (4, 3)


def _controller(kind, net):
    if kind == "pinv":
        return PinvController(FINGER)
    if kind == "dls":
        return DLSController(FINGER)
    return DirectController(net.double())


@SETTINGS
@given(data=st.data(), batch=st.integers(1, 4), kind=st.sampled_from(["pinv", "dls", "direct"]),
       open_loop=st.booleans(), net=random_nets())
def test_reach_is_finite_for_any_finite_targets(data, batch, kind, open_loop, net):
    target = data.draw(tensor_of((batch, 3), st.floats(-0.3, 0.3)))
    u = data.draw(tensor_of((4,), st.floats(0.0, 1.0)))
    q0 = FINGER.lower + u * (FINGER.upper - FINGER.lower)
    res = reach(FINGER, _controller(kind, net), target, q0, dt=0.01, max_duration=0.1, min_duration=0.05,
                open_loop=open_loop)
    t = res.t.shape[0]
    assert res.q.shape == (t, batch, 4) and res.x.shape == (t, batch, 3)
    assert res.error_mm.shape == res.steps.shape == res.peak_joint_speed.shape == res.reached.shape == (batch,)
    assert res.reached.dtype == torch.bool
    assert all_finite(res.q, res.x, res.error_mm, res.peak_joint_speed)
    assert bool(((FINGER.lower <= res.final_q) & (res.final_q <= FINGER.upper)).all())


@SETTINGS
@given(target=st.lists(st.one_of(finite, bad_values, st.text(max_size=3), st.none()), min_size=0, max_size=7),
       q0=st.one_of(st.none(), st.lists(st.one_of(finite, bad_values), min_size=0, max_size=6)))
def test_reach_bad_targets_and_starts_are_value_errors(target, q0):
    try:
        res = reach(FINGER, PinvController(FINGER), target, q0, dt=0.01, max_duration=0.05, min_duration=0.0)
    except ValueError:
        return
    assert all_finite(res.q, res.x, res.error_mm)  # accepted: a valid (3,) target and start


@SETTINGS
@given(batch=st.integers(1, 6), step=st.floats(1e-3, 1.0), seed=st.integers(0, 2**20),
       learner=st.sampled_from(["lstsq", "adam", "sgd"]), k=st.integers(1, 6))
def test_babbling_updates_stay_finite(batch, step, seed, learner, k):
    g = torch.Generator().manual_seed(seed)
    net = DirectNet(FINGER.lower, FINGER.upper, n_basis=k, generator=g, dtype=torch.float64)
    bab = Babbler(FINGER, batch, step_rad=step, generator=g)
    if learner == "lstsq":
        fit = LeastSquaresLearner(net)
    else:
        fit = GradientLearner(net, optimizer=learner)
    for _ in range(3):
        q, dq, dx = bab.cycle()
        assert q.shape == dq.shape == (batch, 4) and dx.shape == (batch, 3)
        loss = fit.step(q, dq, dx)
        assert loss.shape == () and all_finite(loss, q, dq, dx)
    assert all_finite(*net.parameters())
    assert bool(((FINGER.lower <= bab.q) & (bab.q <= FINGER.upper)).all())


@SETTINGS
@given(p0=st.lists(st.one_of(finite, bad_values), min_size=0, max_size=5))
def test_protocol_targets_are_finite_or_value_error(p0):
    try:
        t = protocol.targets(torch.tensor(p0, dtype=torch.float64))
    except ValueError:
        assert len(p0) != 3 or not all(math.isfinite(v) for v in p0)
        return
    assert t.shape == (18, 3) and all_finite(t)


_FIELDS = [f for f in BabbleConfig.__dataclass_fields__ if f not in ("urdf", "device")]


@SETTINGS
@given(field=st.sampled_from(_FIELDS),
       value=st.one_of(st.integers(-5, 10**6), st.floats(allow_nan=True), st.text(max_size=4), st.booleans(),
                       st.none(), st.lists(st.integers(), max_size=2)))
def test_config_validation_accepts_or_raises_value_error(field, value):
    cfg = BabbleConfig(**{field: value})
    try:
        cfg.validate()
    except ValueError as exc:
        assert field in str(exc)


_cells = st.one_of(finite.map(repr), st.text(alphabet="0123456789.-eEnaif ,\"x", max_size=6))


@SETTINGS
@given(header=st.lists(st.sampled_from(["x", "y", "z", "w", ""]), min_size=0, max_size=5),
       rows=st.lists(st.lists(_cells, min_size=0, max_size=5), min_size=0, max_size=4))
def test_csv_reader_returns_finite_rows_or_value_error(header, rows, tmp_path_factory):
    path = tmp_path_factory.mktemp("csv") / "t.csv"
    path.write_text("\n".join([",".join(header), *(",".join(r) for r in rows)]) + "\n")
    try:
        t = read_csv_columns(path, ("x", "y", "z"), name="--targets")
    except ValueError as exc:
        assert str(exc).startswith("--targets:")
        return
    assert t.ndim == 2 and t.shape[1] == 3 and t.shape[0] >= 1 and all_finite(t)
