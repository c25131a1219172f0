"""cortex_ik.mujoco_plant: a batched MuJoCo plant (numpy float64) and the MuJoCo-only replay of its commands.

Fixtures: tests/data/toy_finger.xml (one Shadow-like finger, a J0 tendon servo, a ``home`` keyframe) and
tests/data/toy_two_fingers.xml (two fingers on a palm with its own wrist servo, no keyframe). Bad models are
written into tmp_path by editing those. The MuJoCo tests are skipped without mujoco (through the ``mujoco``
fixture); the missing-mujoco error and the import hygiene are tested without it.
"""

from __future__ import annotations

import builtins
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cortex_ik.mujoco_plant import MujocoPlant, replay, require_mujoco

DATA = Path(__file__).resolve().parent / "data"
FINGER = DATA / "toy_finger.xml"
TWO = DATA / "toy_two_fingers.xml"
SHADOW = Path(__file__).resolve().parents[1] / "robots" / "shadow_hand.xml"
DEG = math.pi / 180


@pytest.fixture(scope="module")
def mujoco():
    return pytest.importorskip("mujoco")


@pytest.fixture
def finger(mujoco) -> MujocoPlant:
    return MujocoPlant(FINGER, 3)


@pytest.fixture
def two(mujoco) -> MujocoPlant:
    return MujocoPlant(TWO, 2)


def _qvel(mujoco, plant: MujocoPlant) -> np.ndarray:
    """(B, nv) joint velocities of the plant's instances, read back through MuJoCo from get_state()."""
    d = mujoco.MjData(plant.model)
    out = []
    for s in plant.get_state():
        mujoco.mj_setState(plant.model, d, s, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        out.append(np.array(d.qvel))
    return np.stack(out)


def _wander(plant: MujocoPlant, steps: int, seed: int = 0) -> np.ndarray:
    """(steps, B, n) a seeded random walk of commands from the start, within range."""
    rng = np.random.default_rng(seed)
    u = np.tile(plant.start, (plant.batch, 1))
    out = []
    for _ in range(steps):
        u = np.clip(u + rng.normal(0.0, 0.05, u.shape), plant.command_lower, plant.command_upper)
        out.append(u)
    return np.stack(out)


def _drive(plant: MujocoPlant, commands: np.ndarray) -> np.ndarray:
    """Apply each (B, n) row for one control period; (steps, B, F, 3) the tips sensed after each."""
    tips = []
    for u in commands:
        plant.apply(u, plant.control_period)
        tips.append(plant.sense()[1])
    return np.stack(tips)


def _write_variant(tmp_path: Path, source: Path, old: str, new: str) -> Path:
    text = source.read_text()
    assert old in text, old
    path = tmp_path / f"variant_{source.name}"
    path.write_text(text.replace(old, new))
    return path


# --------------------------------------------------------------------------------------------- names, shapes
def test_finger_names_shapes_and_timing(finger):
    assert finger.kind == "mujoco" and finger.batch == 3
    assert finger.tips == ["fftip"] and finger.base == "palm"  # one tip: the parent of its topmost actuated body
    assert finger.command_names == ["A_J4", "A_J3", "A_J0"] and finger.held_names == []
    assert finger.proprio_names == ["J4", "J3", "J2", "J1"]
    np.testing.assert_array_equal(finger.command_finger, [0, 0, 0])
    np.testing.assert_array_equal(finger.proprio_finger, [0, 0, 0, 0])
    assert finger.timestep == 0.002
    assert finger.physics_steps_per_command == 3 and finger.control_period == pytest.approx(0.006)  # 2.5 steps up
    np.testing.assert_allclose(finger.command_lower, [-0.349066, -0.261799, 0.0])
    np.testing.assert_allclose(finger.command_upper, [0.349066, 1.570796, 3.141593])
    # The home keyframe (10, 60, 30 degrees), and J0's start command is the tendon length J2 + J1 there.
    np.testing.assert_allclose(finger.start_qpos, [0, 0.174533, 1.047198, 0.523599])
    np.testing.assert_allclose(finger.start, [0, 0.174533, 1.047198 + 0.523599])
    finger.reset(finger.start)
    proprio, tips = finger.sense()
    assert proprio.shape == (3, 4) and tips.shape == (3, 1, 3) and proprio.dtype == tips.dtype == np.float64
    assert finger.get_state().shape == (3, finger.model.nq + finger.model.nv + 1)
    assert finger.site_jacobian().shape == (3, 1, 3, 4)
    assert len(finger.sha256) == 64 and finger.path == FINGER


def test_two_fingers_base_tips_commands_and_held_wrist(two):
    assert two.tips == ["rh_fftip", "b_tip"]  # palm_centre does not end in "tip"
    assert two.base == "palm"  # the tips' deepest common ancestor, below the wrist
    # Fingers in tip order, model order within a finger (the file lists A_bJ2 before rh_A_FFJ3).
    assert two.command_names == ["rh_A_FFJ4", "rh_A_FFJ3", "rh_A_FFJ0", "A_bJ2"]
    assert two.held_names == ["A_WRJ1"]
    assert two.actuator_names == ["rh_A_FFJ4", "A_WRJ1", "A_bJ2", "rh_A_FFJ3", "rh_A_FFJ0"]
    assert two.proprio_names == ["rh_FFJ4", "rh_FFJ3", "rh_FFJ2", "rh_FFJ1", "b_J2", "b_J1"]  # b_J1 is passive
    np.testing.assert_array_equal(two.command_finger, [0, 0, 0, 1])
    np.testing.assert_array_equal(two.proprio_finger, [0, 0, 0, 0, 1, 1])
    # No keyframe: START_DEG for the Shadow joints, mid-range for the others (wrist -0.1, b_J2 0.6, b_J1 0.4).
    np.testing.assert_allclose(two.start_qpos, [-0.1, 0, 10 * DEG, 60 * DEG, 30 * DEG, 0.6, 0.4])
    np.testing.assert_allclose(two.start, [0, 10 * DEG, 90 * DEG, 1.2])  # A_bJ2 has gear 2
    two.reset(two.start)
    wrist = two.model.jnt_qposadr[two.model.joint("WRJ1").id]
    held = two.controls(two.start)[:, 1]  # A_WRJ1, second in model order
    np.testing.assert_allclose(held, -0.1)
    for u in _wander(two, 40):
        two.apply(u, two.control_period)
        np.testing.assert_array_equal(two.controls(u)[:, 1], held)  # the wrist's command never changes
    assert np.abs(two.get_state()[:, 1 + wrist] - -0.1).max() < 0.01


def test_single_tip_on_a_wrist_takes_the_wrist_unless_a_base_is_named(mujoco):
    alone = MujocoPlant(TWO, tips="b_tip")
    assert alone.base == "forearm" and alone.proprio_names == ["WRJ1", "b_J2", "b_J1"]
    assert alone.command_names == ["A_WRJ1", "A_bJ2"]
    held = MujocoPlant(TWO, tips=["b_tip"], base="palm")
    assert held.proprio_names == ["b_J2", "b_J1"] and "A_WRJ1" in held.held_names


def test_command_map_is_the_derivative_of_actuator_length(mujoco, two):
    np.testing.assert_array_equal(two.command_map[2], [0, 0, 1, 1, 0, 0])  # rh_A_FFJ0 on J2 + J1
    np.testing.assert_array_equal(two.command_map[3], [0, 0, 0, 0, 2, 0])  # A_bJ2, gear 2
    m, d = two.model, mujoco.MjData(two.model)
    ids = [m.actuator(n).id for n in two.command_names]

    def lengths(qpos):
        d.qpos[:] = qpos
        mujoco.mj_forward(m, d)
        return np.array(d.actuator_length[ids])

    numeric = np.empty_like(two.command_map)
    for p, name in enumerate(two.proprio_names):
        dq = np.zeros(m.nq)
        dq[m.jnt_qposadr[m.joint(name).id]] = 1e-6
        numeric[:, p] = (lengths(two.start_qpos + dq) - lengths(two.start_qpos - dq)) / 2e-6
    np.testing.assert_allclose(two.command_map, numeric, atol=1e-8)


# ------------------------------------------------------------------------------------------------- dynamics
def test_apply_drives_a_joint_to_its_command_and_clips(finger):
    finger.reset(finger.start)
    u = np.tile(finger.start, (3, 1))
    u[0, 1], u[1, 1], u[2, 1] = 0.8, 0.0, 5.0  # J3; 5 rad is beyond its range, clipped to 1.570796
    for _ in range(100):  # 0.6 s
        finger.apply(u, finger.control_period)
    proprio, tips = finger.sense()
    np.testing.assert_allclose(proprio[:, 1], [0.8, 0.0, 1.570796], atol=0.02)
    assert tips[0, 0, 1] < tips[1, 0, 1]  # more flexion: the tip further toward -y
    assert finger.physics_steps == 500 + 100 * 3  # rest (1 s) + 100 control periods of 3 steps


def test_batched_instances_equal_instances_stepped_alone(finger):
    commands = _wander(finger, 30, seed=1)  # (T, 3, n)
    finger.reset(commands[0])
    batched = _drive(finger, commands)
    for b in range(finger.batch):
        alone = finger.with_batch(1, threads=1)
        alone.reset(commands[0, b])
        np.testing.assert_array_equal(_drive(alone, commands[:, b : b + 1])[:, 0], batched[:, b])
        np.testing.assert_array_equal(alone.get_state()[0], finger.get_state()[b])


def test_thread_count_does_not_change_the_result(finger):
    commands = _wander(finger, 20, seed=2)
    results = []
    for threads in (1, 2, 3):
        plant = finger.with_batch(3, threads=threads)
        plant.reset(commands[0])
        results.append(_drive(plant, commands))
    np.testing.assert_array_equal(results[0], results[1])
    np.testing.assert_array_equal(results[0], results[2])


def test_set_state_repeats_exactly(two):
    two.reset(two.start)
    saved = two.get_state()
    commands = _wander(two, 25, seed=3)
    first = _drive(two, commands)
    two.set_state(saved)
    np.testing.assert_array_equal(_drive(two, commands), first)
    two.set_state(saved[1])  # (S,) broadcast to every instance
    np.testing.assert_array_equal(two.get_state(), np.tile(saved[1], (2, 1)))
    assert not np.array_equal(first[-1], _drive(two, commands[:1])[-1])  # a different start moves differently


def test_reset_brings_the_instances_to_rest(mujoco, finger):
    u = np.tile(finger.start, (3, 1))
    u[:, 1] = [0.0, 0.5, 1.0]
    finger.rest_s = 0.01
    finger.reset(u)
    assert np.abs(_qvel(mujoco, finger)).max() > 0.05  # still moving after 10 ms
    finger.rest_s = 1.0
    finger.reset(u)
    assert np.abs(_qvel(mujoco, finger)).max() < 1e-2  # rad/s (frictionloss is a soft constraint: a slow creep)
    np.testing.assert_allclose(finger.sense()[0][:, 1], [0.0, 0.5, 1.0], atol=0.01)


def test_reset_starts_a_filtered_servo_at_its_command(mujoco, two):
    """A_bJ2 has a first-order filter (its act); reset sets the filter to the command, not to 0."""
    assert two.model.na == 1
    u = np.tile(two.start, (2, 1))
    u[:, 3] = [0.5, 2.0]
    two.rest_s = two.timestep  # one step: an exact filter started at the command stays there
    two.reset(u)
    act_at = mujoco.mj_stateSize(two.model, mujoco.mjtState.mjSTATE_TIME | mujoco.mjtState.mjSTATE_QPOS
                                 | mujoco.mjtState.mjSTATE_QVEL)
    np.testing.assert_allclose(two.get_state()[:, act_at], [0.5, 2.0], rtol=0, atol=1e-15)


def test_with_batch_shares_the_model_and_nothing_else(finger):
    bigger = finger.with_batch(5)
    assert bigger.model is finger.model and bigger.batch == 5 and bigger.threads >= 1
    assert bigger.command_names == finger.command_names and bigger.tips == finger.tips
    bigger.reset(bigger.start)
    finger.reset(finger.start)
    assert bigger.get_state().shape == (5, finger.get_state().shape[1])
    np.testing.assert_array_equal(bigger.get_state()[0], finger.get_state()[0])
    bigger.apply(np.tile(bigger.command_upper, (5, 1)), 0.1)
    assert bigger.physics_steps > finger.physics_steps  # separate counters and states
    assert not np.array_equal(bigger.get_state()[0], finger.get_state()[0])


def test_sense_reports_the_current_state(mujoco, two):
    """Not the state before the last physics step (what mj_step's own sensordata and site_xpos describe)."""
    two.reset(two.start)
    two.apply(np.tile(two.command_upper, (2, 1)), two.timestep)  # one step, moving fast
    proprio, tips = two.sense()
    m, d = two.model, mujoco.MjData(two.model)
    mujoco.mj_setState(m, d, two.get_state()[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    mujoco.mj_kinematics(m, d)
    base = m.body("palm").id
    expected = (d.site_xpos[m.site("b_tip").id] - d.xpos[base]) @ d.xmat[base].reshape(3, 3)
    np.testing.assert_allclose(tips[0, 1], expected, atol=1e-15)
    np.testing.assert_array_equal(proprio[0], [d.qpos[m.jnt_qposadr[m.joint(j).id]] for j in two.proprio_names])


def test_site_jacobian_matches_finite_differences(mujoco, two):
    two.reset(two.start)
    jac = two.site_jacobian()[0]  # (F, 3, P)
    m, d = two.model, mujoco.MjData(two.model)
    mujoco.mj_setState(m, d, two.get_state()[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    qpos, base = np.array(d.qpos), m.body("palm").id

    def tips(q):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        rotation = d.xmat[base].reshape(3, 3)
        return np.stack([(d.site_xpos[m.site(t).id] - d.xpos[base]) @ rotation for t in two.tips])

    for p, name in enumerate(two.proprio_names):
        dq = np.zeros(m.nq)
        dq[m.jnt_qposadr[m.joint(name).id]] = 1e-6
        np.testing.assert_allclose(jac[:, :, p], (tips(qpos + dq) - tips(qpos - dq)) / 2e-6, atol=1e-8)
    assert np.abs(jac[0, :, 4:]).max() == 0 and np.abs(jac[1, :, :4]).max() == 0  # a finger's own joints only


def test_replay_with_mujoco_alone_gives_the_sensed_tips(mujoco, two):
    two.reset(two.start)
    initial = two.integration_state()
    assert initial.shape == (2, mujoco.mj_stateSize(two.model, mujoco.mjtState.mjSTATE_INTEGRATION))
    commands = _wander(two, 120, seed=4)
    ctrl = np.stack([two.controls(u) for u in commands], axis=1)  # (B, T, nu)
    sensed = _drive(two, commands)  # (T, B, F, 3)
    for b in range(2):
        replayed = replay(TWO, initial[b], ctrl[b], two.physics_steps_per_command, two.tips, two.base)
        assert replayed.shape == (120, 2, 3)
        np.testing.assert_allclose(replayed, sensed[:, b], rtol=0, atol=1e-9)
    # The trace's state carries the commands being held: ctrl, every actuator in model order.
    before_ctrl = range(int(mujoco.mjtState.mjSTATE_CTRL).bit_length() - 1)  # mj_getState writes in bit order
    ctrl_at = sum(mujoco.mj_stateSize(two.model, 1 << bit) for bit in before_ctrl)
    np.testing.assert_array_equal(two.integration_state()[:, ctrl_at : ctrl_at + two.model.nu], ctrl[:, -1])


def test_added_sensors_leave_the_dynamics_bit_identical(mujoco, two):
    file_model = mujoco.MjModel.from_xml_path(str(TWO))
    plant_model = two.model
    assert plant_model.nsensor == file_model.nsensor + len(two.tips) + len(two.proprio_names)
    for size in ("nq", "nv", "nu", "na"):
        assert getattr(plant_model, size) == getattr(file_model, size)
    assert plant_model.opt.disableflags == file_model.opt.disableflags  # the sensing copy's flags stay its own
    for spec in (mujoco.mjtState.mjSTATE_FULLPHYSICS, mujoco.mjtState.mjSTATE_INTEGRATION):
        assert mujoco.mj_stateSize(plant_model, spec) == mujoco.mj_stateSize(file_model, spec)
    rng = np.random.default_rng(5)
    lo, hi = file_model.actuator_ctrlrange.T
    schedule = rng.uniform(lo, hi, (12, file_model.nu))  # a new ctrl every 50 steps
    runs = []
    for model in (file_model, plant_model):
        d = mujoco.MjData(model)
        d.qpos[:] = two.start_qpos
        trajectory = []
        for t in range(600):
            d.ctrl[:] = schedule[t // 50]
            mujoco.mj_step(model, d)
            trajectory.append(np.concatenate([d.qpos, d.qvel, d.act, d.qacc_warmstart]))
        runs.append(np.stack(trajectory))
    assert np.abs(runs[0][-1] - runs[0][0]).max() > 0.1  # it moved
    np.testing.assert_array_equal(runs[0], runs[1])


# ----------------------------------------------------------------------------------------------- bad input
def test_no_such_file(mujoco, tmp_path):
    with pytest.raises(ValueError, match=r"^mjcf: no such file .*missing\.xml"):
        MujocoPlant(tmp_path / "missing.xml")


def test_a_file_that_does_not_compile(mujoco, tmp_path):
    bad = _write_variant(tmp_path, FINGER, '<geom name="palm_box"', '<geom typo="1" name="palm_box"')
    with pytest.raises(ValueError) as info:
        MujocoPlant(bad)
    message = str(info.value)
    assert message.startswith(f"mjcf: {bad}: ") and "typo" in message and "\n" not in message


def test_unknown_tip_lists_close_names(finger):
    with pytest.raises(ValueError, match=r"tips: no site 'fftp'; did you mean 'fftip'"):
        MujocoPlant(FINGER, tips="fftp")
    with pytest.raises(ValueError, match=r"base: no body 'plam'; did you mean 'palm'"):
        MujocoPlant(FINGER, base="plam")


@pytest.mark.parametrize(
    ("old", "new"),
    [
        ('<position name="A_J3" joint="J3" ctrlrange="-0.261799 1.570796"/>',
         '<motor name="A_J3" joint="J3" ctrlrange="-1 1"/>'),
        ('<position name="A_J3" joint="J3" ctrlrange="-0.261799 1.570796"/>',
         '<velocity name="A_J3" joint="J3" kv="1" ctrlrange="-1 1"/>'),
        ('<position name="A_J3" joint="J3" ctrlrange="-0.261799 1.570796"/>',
         '<intvelocity name="A_J3" joint="J3" kp="2" actrange="-0.3 1.5" ctrlrange="-1 1"/>'),
    ],
    ids=["motor", "velocity", "intvelocity"],
)
def test_an_actuator_on_a_finger_that_is_not_a_position_servo(finger, tmp_path, old, new):
    bad = _write_variant(tmp_path, FINGER, old, new)
    with pytest.raises(ValueError, match=r"actuator 'A_J3' .*not a position servo \(motor and velocity actuators"):
        MujocoPlant(bad)


def test_a_motor_above_the_base_is_held(two, tmp_path):
    wrist = _write_variant(tmp_path, TWO, '<position name="A_WRJ1" joint="WRJ1" kp="20" ctrlrange="-0.4 0.2"/>',
                           '<motor name="A_WRJ1" joint="WRJ1" ctrlrange="-1 1"/>')
    plant = MujocoPlant(wrist)
    assert plant.held_names == ["A_WRJ1"] and plant.controls(plant.start)[0, 1] == 0.0  # a motor holds 0


def test_an_actuator_spanning_two_fingers(two, tmp_path):
    bad = _write_variant(tmp_path, TWO, '<joint joint="rh_FFJ1" coef="1"/>',
                         '<joint joint="rh_FFJ1" coef="1"/>\n      <joint joint="b_J1" coef="1"/>')
    with pytest.raises(ValueError, match=r"actuator 'rh_A_FFJ0' couples joints of 'rh_fftip' and 'b_tip'"):
        MujocoPlant(bad)


def test_bad_start_postures(finger):
    with pytest.raises(ValueError, match=r"start: 'j3' is neither a joint nor an actuator of this model; did you "
                                         r"mean 'J3'"):
        MujocoPlant(FINGER, start={"j3": 10.0})
    with pytest.raises(ValueError, match=r"start: J3=120 deg is outside its range \[-15, 90\] deg"):
        MujocoPlant(FINGER, start={"J3": 120})
    with pytest.raises(ValueError, match=r"start: J3: expected a finite number"):
        MujocoPlant(FINGER, start={"J3": float("nan")})
    plant = MujocoPlant(FINGER, start={"J3": 45.0})
    np.testing.assert_allclose(plant.start_qpos, [0, 45 * DEG, 1.047198, 0.523599])  # the rest from "home"
    np.testing.assert_allclose(plant.start[1], 45 * DEG)


def test_a_command_without_any_range(two, tmp_path):
    bad = _write_variant(tmp_path, TWO, '<joint name="b_J2" axis="1 0 0" range="0 1.2"/>',
                         '<joint name="b_J2" axis="1 0 0" limited="false"/>')
    bad = _write_variant(tmp_path, bad, 'ctrlrange="0 2.4"', 'ctrllimited="false"')
    with pytest.raises(ValueError, match=r"actuator 'A_bJ2' has no ctrlrange and its joints no range"):
        MujocoPlant(bad)


def test_bad_commands_and_states(finger):
    n = len(finger.command_names)
    with pytest.raises(ValueError, match=r"commands: expected shape \(3, 3\) or \(3,\), got \(2, 3\)"):
        finger.apply(np.zeros((2, n)), 0.01)
    with pytest.raises(ValueError, match=r"commands: expected finite values"):
        finger.apply(np.full(n, np.nan), 0.01)
    with pytest.raises(ValueError, match=r"seconds: expected a finite positive number"):
        finger.apply(finger.start, 0.0)
    with pytest.raises(ValueError, match=r"state: expected shape"):
        finger.set_state(np.zeros(3))
    with pytest.raises(ValueError, match=r"batch: expected a positive integer"):
        finger.with_batch(0)


def test_missing_mujoco_is_a_one_line_value_error(monkeypatch):
    """Runs without mujoco installed: the import itself is made to fail."""
    real_import = builtins.__import__

    def no_mujoco(name, *args, **kwargs):
        if name == "mujoco" or name.startswith("mujoco."):
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_mujoco)
    for name in [m for m in sys.modules if m == "mujoco" or m.startswith("mujoco.")]:
        monkeypatch.delitem(sys.modules, name)
    with pytest.raises(ValueError, match=r'^mujoco is not installed: pip install -e "\.\[sim\]"$'):
        require_mujoco()
    with pytest.raises(ValueError, match=r"^mujoco is not installed"):
        MujocoPlant(FINGER)


def test_importing_cortex_ik_and_this_module_does_not_need_mujoco():
    """With mujoco unimportable (sys.modules entry None), both imports still work. (Whether mujoco gets imported
    when it *is* installed is not ours to promise: pytorch_kinematics imports it, if present, for its MJCF
    parser.)"""
    code = "import sys; sys.modules['mujoco'] = None; import cortex_ik, cortex_ik.mujoco_plant"
    subprocess.run([sys.executable, "-c", code], check=True)


# --------------------------------------------------------------------------------------- the shipped hand
@pytest.mark.skipif(not SHADOW.is_file(), reason="robots/shadow_hand.xml not present")
def test_the_shipped_hand_defaults(mujoco):
    hand = MujocoPlant(SHADOW, 2)
    assert hand.tips == ["rh_fftip", "rh_mftip", "rh_rftip", "rh_lftip", "rh_thtip"] and hand.base == "rh_palm"
    assert sorted(hand.command_names) == sorted(hand.actuator_names) and hand.held_names == []
    assert len(hand.proprio_names) == hand.model.njnt
    hand.reset(hand.start)
    proprio, tips = hand.sense()
    ff = [hand.proprio_names.index(f"rh_FFJ{j}") for j in (4, 3, 2, 1)]
    np.testing.assert_allclose(proprio[:, ff], np.tile(np.array([0, 10, 60, 30]) * DEG, (2, 1)), atol=0.05)
    np.testing.assert_allclose(tips[:, 0], np.tile([0.033, -0.05691, 0.14335], (2, 1)), atol=0.003)
