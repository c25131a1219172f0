"""The two user-plant files (DESIGN.md, "Plants"): ``examples/user_plant_finger.py`` and the hidden benchmark plant
``tests/data/user_plant_hidden.py``, loaded by path as the library loads them, checked against the protocol."""

from __future__ import annotations

import ast
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
FILES = {
    "example": ROOT / "examples" / "user_plant_finger.py",
    "hidden": ROOT / "tests" / "data" / "user_plant_hidden.py",
}


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(f"_user_plant_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


MODULES = {key: _load(path) for key, path in FILES.items()}


@pytest.fixture(params=sorted(FILES))
def mod(request):
    return MODULES[request.param]


def _grid(plant, rng: np.random.Generator, batch: int) -> np.ndarray:
    """``batch`` random commands inside the plant's command range (5 % margin)."""
    lo, hi = np.asarray(plant.command_lower), np.asarray(plant.command_upper)
    margin = 0.05 * (hi - lo)
    return rng.uniform(lo + margin, hi - margin, size=(batch, lo.size))


def _true(mod, proprio: np.ndarray) -> np.ndarray:
    """The TRUE joint angles from the sensed ones (the module's own hidden offsets)."""
    return proprio - np.asarray(mod.JOINT_OFFSETS_RAD)


def test_pure_numpy_files():
    for path in FILES.values():
        imported = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom):
                imported.add((node.module or "").split(".")[0])
        assert imported <= {"__future__", "math", "numpy"}, (path.name, imported)


def test_hidden_plant_differs_from_the_example():
    ex, hid = MODULES["example"], MODULES["hidden"]
    for name in ("LINKS_M", "KNUCKLE_M", "JOINT_OFFSETS_RAD", "COUPLING_RATIO", "TAU_S"):
        assert getattr(ex, name) != getattr(hid, name), name
    assert not hasattr(ex, "DROOP_RAD") and hid.DROOP_RAD > 0


def test_description_attributes(mod):
    plant = mod.make_plant(2)
    n = len(plant.command_names)
    assert n == 3 and all(isinstance(name, str) for name in plant.command_names)
    for name in ("command_lower", "command_upper", "start"):
        arr = np.asarray(getattr(plant, name))
        assert arr.shape == (n,) and arr.dtype == np.float64, name
    lo, hi, start = (np.asarray(getattr(plant, k)) for k in ("command_lower", "command_upper", "start"))
    assert np.all(lo < hi) and np.all(lo <= start) and np.all(start <= hi)
    np.testing.assert_allclose(start, 0.5 * (lo + hi))
    assert list(plant.tips) == ["tip"]
    assert len(plant.proprio_names) == 4 and len(set(plant.proprio_names)) == 4
    assert list(plant.command_finger) == [0, 0, 0] and list(plant.proprio_finger) == [0, 0, 0, 0]
    # The description cannot be mutated through what it hands out.
    plant.command_lower[0] = 99.0
    assert plant.command_lower[0] == lo[0]


def test_sense_shapes_and_dtypes(mod):
    for batch in (1, 4):
        plant = mod.make_plant(batch)
        proprio, tips = plant.sense()
        assert proprio.shape == (batch, 4) and proprio.dtype == np.float64
        assert tips.shape == (batch, 1, 3) and tips.dtype == np.float64
        assert np.all(np.isfinite(proprio)) and np.all(np.isfinite(tips))
        state = plant.get_state()
        assert state.ndim == 2 and state.shape[0] == batch and state.dtype == np.float64


def test_reset_then_sense(mod):
    rng = np.random.default_rng(0)
    plant = mod.make_plant(64)
    commands = _grid(plant, rng, 64)
    plant.reset(commands)
    proprio, tips = plant.sense()
    assert np.all(np.isfinite(proprio)) and np.all(np.isfinite(tips))
    # A finger's tip: within reach of the palm, never farther than 0.2 m.
    assert np.all(np.linalg.norm(tips, axis=-1) < 0.2)
    # At rest the servos sit at their commands (the hidden plant's MCP within its small load error).
    error = proprio[:, :3] - commands
    droop = getattr(mod, "DROOP_RAD", 0.0)
    np.testing.assert_allclose(error[:, [0, 2]], 0.0, atol=1e-12)
    assert np.max(np.abs(error[:, 1])) <= droop + 1e-12
    # Different commands, different tips (each command moves the tip).
    assert np.ptp(tips[:, 0], axis=0).min() > 0.005


def test_reset_saturates_out_of_range_commands(mod):
    plant = mod.make_plant(1)
    hi = np.asarray(plant.command_upper)
    plant.reset((hi + 0.5)[None])
    above = plant.sense()
    plant.reset(hi[None])
    np.testing.assert_array_equal(above[0], plant.sense()[0])
    np.testing.assert_array_equal(above[1], plant.sense()[1])


def test_held_command_converges_to_rest(mod):
    rng = np.random.default_rng(1)
    plant = mod.make_plant(8)
    start = np.broadcast_to(np.asarray(plant.start), (8, 3))
    commands = _grid(plant, rng, 8)
    plant.reset(start)
    plant.apply(commands, 0.01)
    moving = plant.sense()
    plant.apply(commands, 1.5)
    settled = plant.sense()
    rest = mod.make_plant(8)
    rest.reset(commands)
    goal = rest.sense()
    np.testing.assert_allclose(settled[0], goal[0], atol=1e-9)
    np.testing.assert_allclose(settled[1], goal[1], atol=1e-9)
    # Lag: 10 ms in, the finger is still well short of its rest posture.
    assert np.max(np.abs(moving[1] - goal[1])) > 1e-3
    # A held command at rest stays at rest.
    plant.apply(commands, 0.2)
    np.testing.assert_allclose(plant.sense()[1], goal[1], atol=1e-12)


def test_servo_lag_is_first_order_with_a_rate_limit(mod):
    plant = mod.make_plant(1)
    start = np.asarray(plant.start)[None]
    # A small step (below the rate limit): the remaining error decays as exp(-t / tau).
    step = start + np.array([[0.0, 0.02, 0.0]])
    plant.reset(start)
    before = plant.sense()[0][0, 1]
    plant.apply(step, 0.010)
    after = plant.sense()[0][0, 1]
    rest = mod.make_plant(1)
    rest.reset(step)
    goal = rest.sense()[0][0, 1]
    np.testing.assert_allclose((goal - after) / (goal - before), math.exp(-0.010 / mod.TAU_S), rtol=2e-3)
    # A large step: the joint moves at the rate limit.
    plant.reset(start)
    plant.apply(start + np.array([[0.0, 0.6, 0.0]]), 0.020)
    moved = plant.sense()[0][0, 1] - before
    np.testing.assert_allclose(moved, mod.RATE_LIMIT_RAD_S * 0.020, atol=2e-4)
    # Zero seconds change nothing; a fraction of a substep moves part of the way.
    plant.reset(start)
    plant.apply(step, 0.0)
    assert plant.sense()[0][0, 1] == before
    plant.apply(step, 0.0004)
    assert before < plant.sense()[0][0, 1] < before + 0.02 * (1 - math.exp(-0.001 / mod.TAU_S))


def test_passive_joint_follows_the_coupling(mod):
    plant = mod.make_plant(1)
    lo, hi = np.asarray(plant.command_lower), np.asarray(plant.command_upper)
    commands = np.tile(np.asarray(plant.start), (21, 1))
    commands[:, 2] = np.linspace(lo[2], hi[2], 21)
    readings = []
    for row in commands:
        plant.reset(row[None])
        readings.append(plant.sense()[0][0])
        plant.apply((row + np.array([0.1, -0.2, 0.3]))[None], 0.013)  # mid-movement too
        readings.append(plant.sense()[0][0])
    true = _true(mod, np.array(readings))
    np.testing.assert_allclose(true[:, 3], mod.dip_from_pip(true[:, 2]), atol=1e-12)
    # Seen from the sensed angles only: the DIP tracks the PIP at about the coupling ratio.
    proprio = np.array(readings)
    slope = np.polyfit(proprio[:, 2], proprio[:, 3], 1)[0]
    assert abs(slope - mod.COUPLING_RATIO) < 0.1
    assert np.all(np.diff(proprio[::2, 3]) > 0)  # monotone in the PIP


def test_encoder_offset_hides_the_kinematic_zero(mod):
    plant = mod.make_plant(1)
    plant.reset(np.zeros((1, 3)))
    proprio, tips = plant.sense()
    true = _true(mod, proprio)
    assert np.max(np.abs(true[0, :3])) > math.radians(2.0)  # a zero command is not the kinematic zero
    straight = mod.fingertip(np.zeros(4))
    assert np.linalg.norm(tips[0, 0] - straight) > 1e-3


def test_state_capture_repeats_exactly(mod):
    rng = np.random.default_rng(2)
    plant = mod.make_plant(3)
    plant.reset(_grid(plant, rng, 3))
    plant.apply(_grid(plant, rng, 3), 0.017)  # mid-movement
    state = plant.get_state()
    sequence = [(_grid(plant, rng, 3), s) for s in (0.005, 0.0125, 0.03, 0.005)]

    def run():
        out = []
        for commands, seconds in sequence:
            plant.apply(commands, seconds)
            out.append(plant.sense())
        return out

    first = run()
    plant.set_state(state)
    second = run()
    for (p1, t1), (p2, t2) in zip(first, second, strict=True):
        np.testing.assert_array_equal(p1, p2)
        np.testing.assert_array_equal(t1, t2)
    # get_state hands out a copy; set_state keeps its own.
    snapshot = plant.get_state()
    snapshot[:] = 0.0
    assert not np.array_equal(plant.get_state(), snapshot)
    fresh = mod.make_plant(3)
    fresh.set_state(state)
    state[:] = 0.0
    plant.set_state(fresh.get_state())
    np.testing.assert_array_equal(plant.get_state(), fresh.get_state())


def test_batched_instances_are_independent(mod):
    rng = np.random.default_rng(3)
    three, one = mod.make_plant(3), mod.make_plant(1)
    start = _grid(three, rng, 3)
    three.reset(start)
    one.reset(start[:1])
    for seconds in (0.005, 0.005, 0.021, 0.3):
        commands = _grid(three, rng, 3)
        three.apply(commands, seconds)
        one.apply(commands[:1], seconds)
        (p3, t3), (p1, t1) = three.sense(), one.sense()
        np.testing.assert_allclose(p3[:1], p1, rtol=0, atol=1e-15)
        np.testing.assert_allclose(t3[:1], t1, rtol=0, atol=1e-15)
    assert not np.allclose(p3[0], p3[1])


def test_wrong_inputs_raise_value_error(mod):
    plant = mod.make_plant(2)
    good = np.tile(np.asarray(plant.start), (2, 1))
    before = plant.sense()[0]
    with pytest.raises(ValueError, match=r"commands: expected shape \(2, 3\), got \(2, 2\)"):
        plant.reset(good[:, :2])
    with pytest.raises(ValueError, match=r"commands: expected shape \(2, 3\), got \(3,\)"):
        plant.apply(good[0], 0.01)
    with pytest.raises(ValueError, match=r"commands: expected shape \(2, 3\), got \(3, 3\)"):
        plant.apply(np.tile(good[:1], (3, 1)), 0.01)
    with pytest.raises(ValueError, match="commands: expected finite"):
        plant.apply(np.full((2, 3), np.nan), 0.01)
    with pytest.raises(ValueError, match="commands"):
        plant.apply([["a", "b", "c"], ["d", "e", "f"]], 0.01)
    with pytest.raises(ValueError, match="seconds"):
        plant.apply(good, -0.01)
    with pytest.raises(ValueError, match="seconds"):
        plant.apply(good, float("inf"))
    with pytest.raises(ValueError, match=r"state: expected shape \(2, 3\), got \(1, 3\)"):
        plant.set_state(plant.get_state()[:1])
    for batch in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="batch"):
            mod.make_plant(batch)
    # Nothing moved on a refused call; lists are fine array-likes.
    plant.apply(good.tolist(), 0.0)
    np.testing.assert_array_equal(plant.sense()[0], before)


def test_hidden_gravity_load_is_small():
    mod = MODULES["hidden"]
    rng = np.random.default_rng(4)
    loaded = mod.make_plant(200)
    commands = _grid(loaded, rng, 200)
    unloaded = mod.FingerPlant(200, droop_rad=0.0)
    loaded.reset(commands)
    unloaded.reset(commands)
    gap = np.linalg.norm(loaded.sense()[1] - unloaded.sense()[1], axis=-1)
    assert 0.1e-3 < gap.max() < 0.5e-3
    # Pointing out horizontally the load flexes the MCP (gravity along −y pulls the tip palmar).
    flat = np.array([[0.0, mod.JOINT_OFFSETS_RAD[1], mod.JOINT_OFFSETS_RAD[2]]])  # true MCP = PIP = 0
    one = mod.make_plant(1)
    one.reset(flat)
    assert one.sense()[0][0, 1] - flat[0, 1] == pytest.approx(mod.DROOP_RAD, rel=2e-5)
