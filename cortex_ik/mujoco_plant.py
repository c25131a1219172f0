"""A MuJoCo model as a batched plant: position-servo commands in, joint angles and fingertips sensed out.

:class:`MujocoPlant` runs ``B`` instances of one MJCF model. A command vector (one entry per position actuator that
moves a fingertip relative to the base) is held for a while, and all ``B`` instances are stepped by one
``mujoco.rollout`` call on a thread pool; the plant is then sensed: the joint angles of the base → tip chains and
the tip sites in the base frame. Everything is numpy float64; the physics runs at the model's own timestep and the
model is the file's, unmodified (position sensors for the tips and joints are added in memory, which leaves the
dynamics bit-identical, see :attr:`MujocoPlant.model`).

Sensing reports the state the plant is in now. ``mj_step`` computes its sensors (and ``site_xpos``) *before* it
integrates, so the sensor values of a step's output describe the state one physics step earlier; the plant
therefore senses with one extra sensor-only rollout step from the current state, whose dynamics are switched off
and whose result is discarded. :func:`replay` reports the same positions (``mj_kinematics`` after the steps), so
anyone can re-run a recorded reach with MuJoCo alone.

``mujoco`` is an optional dependency: importing this module never imports it; building a plant or calling
:func:`replay` does, through :func:`require_mujoco`.
"""

from __future__ import annotations

import copy
import hashlib
import math
import os
import time
from pathlib import Path

import numpy as np

from cortex_ik._validate import check_int, suggest
from cortex_ik.protocol import START_DEG

__all__ = ["MujocoPlant", "replay", "require_mujoco"]

#: Name prefix of the sensors the plant adds in memory (never written to a file).
_SENSOR_PREFIX = "cortex_ik/"
#: How many (control, state) output buffers :meth:`MujocoPlant.apply` keeps, by step count.
_BUFFERS_KEPT = 4


def require_mujoco():
    """Import and return ``mujoco`` (with ``mujoco.rollout``).

    Raises:
        ValueError: mujoco is not installed.
    """
    try:
        import mujoco
        import mujoco.rollout  # noqa: F401  (a submodule: imported for its side effect on ``mujoco``)
    except ImportError:
        raise ValueError('mujoco is not installed: pip install -e ".[sim]"') from None
    return mujoco


def _compile_file(path: str | Path):
    """(resolved path, the file's bytes, the compiled unmodified model, its MjSpec) for an MJCF file.

    Raises:
        ValueError: no such file, or MuJoCo cannot compile it (its message, first line).
    """
    mujoco = require_mujoco()
    path = Path(path).expanduser().resolve()
    if not path.is_file():
        raise ValueError(f"mjcf: no such file {str(path)!r}")
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
        spec = mujoco.MjSpec.from_file(str(path))
    except ValueError as exc:
        first = next((line.strip() for line in str(exc).splitlines() if line.strip()), type(exc).__name__)
        raise ValueError(f"mjcf: {path}: {first}") from None
    return path, path.read_bytes(), model, spec


def _names(model, kind: str, count: int) -> list[str]:
    return [getattr(model, kind)(i).name for i in range(count)]


def _parse_tips(tips, model) -> list[str]:
    """Tip site names: a list or comma string, default every site whose name ends in ``tip`` (model order)."""
    sites = _names(model, "site", model.nsite)
    if tips is None:
        out = [s for s in sites if s.endswith("tip")]
        if not out:
            raise ValueError("tips: no site name ends in 'tip'; name the tip sites (tips=...)")
        return out
    out = [t.strip() for t in tips.split(",")] if isinstance(tips, str) else [str(t).strip() for t in tips]
    if not out or any(not t for t in out):
        raise ValueError(f"tips: expected site names, got {tips!r}")
    for t in out:
        if t not in sites:
            raise ValueError(f"tips: no site {t!r}; {suggest(t, sites, what='sites')}")
    if len(set(out)) != len(out):
        raise ValueError(f"tips: a site is named twice in {out}")
    return out


def _ancestors(model, body: int) -> list[int]:
    """``body`` and every body above it, up to and including the world (0)."""
    out = [body]
    while out[-1] != 0:
        out.append(int(model.body_parentid[out[-1]]))
    return out


def _actuator_joints(mujoco, model, a: int) -> tuple[dict[int, float], int | None]:
    """The joints actuator ``a``'s transmission moves, {joint id: d(length)/d(angle)}, and, for a transmission
    whose joints cannot be listed (site, body, slider-crank, spatial tendon), the body it acts on, else None."""
    trn = int(model.actuator_trntype[a])
    target = int(model.actuator_trnid[a, 0])
    gear = float(model.actuator_gear[a, 0])
    if trn in (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT)):
        return {target: gear}, None
    if trn == int(mujoco.mjtTrn.mjTRN_TENDON):
        adr, num = int(model.tendon_adr[target]), int(model.tendon_num[target])
        wraps = range(adr, adr + num)
        if all(int(model.wrap_type[w]) == int(mujoco.mjtWrap.mjWRAP_JOINT) for w in wraps):
            coefs: dict[int, float] = {}
            for w in wraps:
                j = int(model.wrap_objid[w])
                coefs[j] = coefs.get(j, 0.0) + gear * float(model.wrap_prm[w])
            return coefs, None
        sites = [int(model.wrap_objid[w]) for w in wraps if int(model.wrap_type[w]) == int(mujoco.mjtWrap.mjWRAP_SITE)]
        return {}, int(model.site_bodyid[sites[-1]]) if sites else 0
    if trn == int(mujoco.mjtTrn.mjTRN_BODY):
        return {}, target
    return {}, int(model.site_bodyid[target])  # site, slider-crank


def _filter_dyntypes(mujoco) -> set[int]:
    """The dynamics types of a position servo with a first-order filter (its act is the filtered command)."""
    return {int(mujoco.mjtDyn.mjDYN_FILTER), int(mujoco.mjtDyn.mjDYN_FILTEREXACT)}


def _is_position_servo(mujoco, model, a: int) -> bool:
    """gain fixed, bias affine with bias = -kp·length - kv·velocity (kv >= 0), no integrator in front."""
    gain, bias = model.actuator_gainprm[a], model.actuator_biasprm[a]
    return (
        int(model.actuator_gaintype[a]) == int(mujoco.mjtGain.mjGAIN_FIXED)
        and int(model.actuator_biastype[a]) == int(mujoco.mjtBias.mjBIAS_AFFINE)
        and int(model.actuator_dyntype[a]) in (_filter_dyntypes(mujoco) | {int(mujoco.mjtDyn.mjDYN_NONE)})
        and gain[0] > 0
        and bias[1] == -gain[0]
        and bias[2] <= 0
    )


def _chains(mujoco, m, tips: list[str], tip_bodies: list[int], base_id: int):
    """The base → tip chains: ({joint id: finger}, {body id: finger}, the hinge/slide joint ids fingers in tip
    order, root → tip). A chain is the bodies strictly below the base down to the tip's body.

    Raises:
        ValueError: a tip on the base body, a joint on two chains, a ball/free or unnamed joint on a chain.
    """
    base = m.body(base_id).name
    owner: dict[int, int] = {}
    on_chain: dict[int, int] = {}
    joints: list[int] = []
    hinge_or_slide = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    for f, (tip, body) in enumerate(zip(tips, tip_bodies, strict=True)):
        above = _ancestors(m, body)
        chain = above[: above.index(base_id)][::-1]
        if not chain:
            raise ValueError(f"tips: site {tip!r} is on the base body {base!r}; a tip must end a finger")
        for b in chain:
            on_chain.setdefault(b, f)
            for j in range(int(m.body_jntadr[b]), int(m.body_jntadr[b]) + int(m.body_jntnum[b])):
                name = m.joint(j).name
                if j in owner:
                    raise ValueError(f"base: joint {name!r} is on the chains of tips {tips[owner[j]]!r} and {tip!r} "
                                     f"below the base {base!r}; fingers must not share a joint (choose another base "
                                     "or other tips)")
                if int(m.jnt_type[j]) not in hinge_or_slide:
                    raise ValueError(f"mjcf: joint {name or j!r} on the chain of tip {tip!r} is a ball or free joint; "
                                     "only hinge and slide joints are supported below the base")
                if not name:
                    raise ValueError(f"mjcf: joint #{j} on the chain of tip {tip!r} has no name; name it")
                owner[j] = f
                joints.append(j)
    return owner, on_chain, joints


def _commands(mujoco, m, tips, moves, owner, on_chain, names) -> list[tuple[int, int]]:
    """(actuator id, finger) of every actuator that moves a chain joint, fingers in tip order, model order within.

    Raises:
        ValueError: such an actuator that is not a position servo, couples two fingers (or a finger and a joint
            off the chains), or moves a chain through a site, body, slider-crank or spatial-tendon transmission.
    """
    out = []
    for a, (coefs, body) in enumerate(moves):
        if body is not None and body in on_chain:
            raise ValueError(f"mjcf: actuator {names[a]!r} moves the chain of tip {tips[on_chain[body]]!r} through a "
                             "site, body, slider-crank or spatial-tendon transmission; only joint and fixed-tendon "
                             "position actuators are supported")
        fingers = sorted({owner[j] for j in coefs if j in owner})
        if not fingers:
            continue
        if len(fingers) > 1 or any(j not in owner for j in coefs):
            where = [repr(tips[f]) for f in fingers] + (["joints off the chains"] if len(fingers) == 1 else [])
            raise ValueError(f"mjcf: actuator {names[a]!r} couples joints of {' and '.join(where)} "
                             f"({', '.join(m.joint(j).name for j in coefs)}); an actuator must move one finger")
        if not _is_position_servo(mujoco, m, a):
            raise ValueError(f"mjcf: actuator {names[a]!r} drives the chain of tip {tips[fingers[0]]!r} but is not a "
                             "position servo (motor and velocity actuators are not supported)")
        out.append((a, fingers[0]))
    return sorted(out, key=lambda af: (af[1], af[0]))


class MujocoPlant:
    """``B`` instances of an MJCF model driven by its position servos and sensed at the fingertips.

    Commands are the position actuators (joint or fixed-tendon transmission) that move a tip relative to the base,
    fingers in tip order, model order within a finger; each is clipped to its ``ctrlrange``. Every other actuator
    (``held_names``: a wrist above the base, say) is held at its start command. Proprioception is the angle of
    every hinge and slide joint on the base → tip chains, passive ones included. Positions are metres in the base
    body's frame.

    Args:
        path: the MJCF file, used unmodified.
        batch: B, the number of instances.
        tips: tip site names, a list or a comma-separated string (default: every site whose name ends in ``tip``,
            in model order).
        base: the body whose frame positions are expressed in (default: the deepest common ancestor of the tip
            sites' bodies; for a single tip, the parent of the topmost body on its chain that an actuator moves).
        start: {joint name: value} overriding the start posture, degrees for a hinge, metres for a slide. Joints
            not named come from the keyframe ``home`` if the model has one, else
            :data:`cortex_ik.protocol.START_DEG` by joint name, else the middle of their range (``qpos0`` for a
            joint without one).
        control_period: seconds a command is held, rounded to a whole number of physics steps (at least one);
            the rounded value is :attr:`control_period`.
        threads: rollout threads (default ``min(batch, os.cpu_count())``).

    Attributes:
        batch, threads: B and the rollout thread count.
        path, sha256: the resolved MJCF file and the sha256 of its bytes.
        model: the compiled model, the file's plus in-memory position sensors (same sizes, same dynamics).
        timestep, physics_steps_per_command, control_period: seconds, steps, seconds.
        tips, base: tip site names (F) and the base body name.
        actuator_names: every actuator of the model, model order (what :meth:`controls` returns columns for).
        command_names: the n commanded actuators. command_lower, command_upper: (n,) their range.
        command_finger: (n,) int, the index into ``tips`` of the finger each command moves.
        proprio_names: the P sensed joints, fingers in tip order, root → tip. proprio_finger: (P,) int.
        command_map: (n, P) d(actuator length)/d(joint angle): the gear for a joint actuator, gear × the tendon's
            coefficients for a tendon actuator.
        start: (n,) the commands at the start posture (the actuator lengths there, within range).
        start_qpos: (nq,) the start posture.
        held_names: the actuators that are not commanded, held at their start command (a position servo's
            length at the start posture, 0 for any other actuator, within its range).
        rest_s: seconds :meth:`reset` simulates to bring the instances to rest (default 1.0).
        physics_steps: physics steps taken per instance. physics_seconds: wall seconds spent stepping in rollout.
        sense_seconds: wall seconds spent in the sensor-only rollouts of :meth:`sense`.

    Until the first :meth:`reset`, every instance is at the start posture with zero velocity, not yet settled.

    Raises:
        ValueError: a missing or uncompilable file, an unknown tip, base or start joint, a start value outside its
            joint's range, an actuator on a finger chain that is not a position servo or that couples two
            fingers, or mujoco not installed.
    """

    kind = "mujoco"

    def __init__(self, path, batch: int = 1, *, tips=None, base: str | None = None, start: dict | None = None,
                 control_period: float = 0.005, threads: int | None = None):
        mujoco = require_mujoco()
        check_int("batch", batch)
        if threads is not None:
            check_int("threads", threads)
        if not (_is_number(control_period) and math.isfinite(control_period) and control_period > 0):
            raise ValueError(f"control_period: expected a finite positive number of seconds, got {control_period!r}")
        self.path, data, file_model, spec = _compile_file(path)
        self.sha256 = hashlib.sha256(data).hexdigest()
        m = file_model
        self.timestep = float(m.opt.timestep)
        self.physics_steps_per_command = _steps(control_period, self.timestep)
        self.control_period = self.physics_steps_per_command * self.timestep
        self.rest_s = 1.0

        self.tips = _parse_tips(tips, m)
        tip_bodies = [int(m.site_bodyid[m.site(t).id]) for t in self.tips]
        self.actuator_names = [n or f"#{a}" for a, n in enumerate(_names(m, "actuator", m.nu))]
        moves = [_actuator_joints(mujoco, m, a) for a in range(m.nu)]
        base_id = self._find_base(m, base, tip_bodies, moves)
        self.base = m.body(base_id).name

        owner, on_chain, proprio_ids = _chains(mujoco, m, self.tips, tip_bodies, base_id)
        # each body's finger: that of the first body on a chain at or above it (-1: the base, the world, the rest)
        self._body_finger = np.asarray([next((on_chain[a] for a in _ancestors(m, b) if a in on_chain), -1)
                                        for b in range(m.nbody)], dtype=np.int64)
        self.proprio_names = [m.joint(j).name for j in proprio_ids]
        # every sensed joint a hinge: the fingertips are then sums of products of cos and sin of the sensed angles,
        # which a Fourier position model learns exactly (cortex_ik.training.BabbleConfig.position_basis)
        self.proprio_revolute = all(int(m.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_HINGE) for j in proprio_ids)
        self.proprio_finger = np.asarray([owner[j] for j in proprio_ids], dtype=np.int64)
        commands = _commands(mujoco, m, self.tips, moves, owner, on_chain, self.actuator_names)
        if not commands:
            raise ValueError(f"mjcf: no position actuator moves the tips {self.tips} relative to the base "
                             f"{self.base!r}")
        self._command_ids = np.asarray([a for a, _ in commands], dtype=np.int64)
        self.command_finger = np.asarray([f for _, f in commands], dtype=np.int64)
        self.command_names = [self.actuator_names[a] for a in self._command_ids]
        self.held_names = [self.actuator_names[a] for a in range(m.nu) if a not in set(self._command_ids.tolist())]
        column = {j: i for i, j in enumerate(proprio_ids)}
        self.command_map = np.zeros((len(commands), len(proprio_ids)))
        for r, a in enumerate(self._command_ids):
            for j, c in moves[a][0].items():
                self.command_map[r, column[j]] = c
        lower, upper = np.empty(m.nu), np.empty(m.nu)
        for a in range(m.nu):
            lower[a], upper[a] = _actuator_range(m, a, moves[a][0])
        self.command_lower, self.command_upper = lower[self._command_ids], upper[self._command_ids]
        for name, lo, hi in zip(self.command_names, self.command_lower, self.command_upper, strict=True):
            if not (math.isfinite(lo) and math.isfinite(hi)):
                raise ValueError(f"mjcf: actuator {name!r} has no ctrlrange and its joints no range; give it a "
                                 "ctrlrange")

        # The start posture and the commands that hold it.
        self.start_qpos = _start_qpos(mujoco, m, start)
        scratch = mujoco.MjData(m)
        scratch.qpos[:] = self.start_qpos
        mujoco.mj_forward(m, scratch)
        length = np.array(scratch.actuator_length)
        servo = np.array([_is_position_servo(mujoco, m, a) for a in range(m.nu)], dtype=bool)
        start_ctrl = np.clip(np.where(servo, length, 0.0), lower, upper)  # (nu,)
        self._start_ctrl = start_ctrl
        self.start = start_ctrl[self._command_ids].copy()

        self.model = self._with_sensors(mujoco, spec, file_model, proprio_ids)
        self._sense_model = _sensor_only(mujoco, self.model)
        self._act_filter = [(int(m.actuator_actadr[a]), a) for a in range(m.nu) if m.actuator_actnum[a] == 1
                            and int(m.actuator_dyntype[a]) in _filter_dyntypes(mujoco)]
        integrator = int(mujoco.mjtDyn.mjDYN_INTEGRATOR)
        self._act_integrator = [(int(m.actuator_actadr[a]), length[a]) for a in range(m.nu)
                                if m.actuator_actnum[a] == 1 and int(m.actuator_dyntype[a]) == integrator]
        self._act_offset = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_TIME | mujoco.mjtState.mjSTATE_QPOS
                                               | mujoco.mjtState.mjSTATE_QVEL)
        scratch = mujoco.MjData(self.model)
        scratch.qpos[:] = self.start_qpos
        self._start_state = np.empty(mujoco.mj_stateSize(self.model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
        mujoco.mj_getState(self.model, scratch, self._start_state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        self._threads_arg = threads
        self._init_batch(batch, threads)

    # ----------------------------------------------------------------------------------------------- building
    def _find_base(self, m, base, tip_bodies, moves) -> int:
        if base is not None:
            bodies = _names(m, "body", m.nbody)
            if base not in bodies:
                raise ValueError(f"base: no body {base!r}; {suggest(base, bodies, what='bodies')}")
            base_id = m.body(base).id
            for tip, b in zip(self.tips, tip_bodies, strict=True):
                if base_id not in _ancestors(m, b):
                    raise ValueError(f"base: body {base!r} is not above tip {tip!r}")
            return base_id
        if len(tip_bodies) > 1:
            common = set(_ancestors(m, tip_bodies[0]))
            for b in tip_bodies[1:]:
                common &= set(_ancestors(m, b))
            base_id = max(common, key=lambda b: len(_ancestors(m, b)))  # the deepest
        else:
            chain = _ancestors(m, tip_bodies[0])  # tip -> world
            moved = {int(m.jnt_bodyid[j]) for coefs, _ in moves for j in coefs}
            actuated = [b for b in chain if b in moved]
            base_id = int(m.body_parentid[actuated[-1]]) if actuated else chain[-2] if len(chain) > 1 else 0
        if not m.body(base_id).name:
            raise ValueError(f"base: the default base (body #{base_id}) has no name; name it or pass base=")
        return base_id

    def _with_sensors(self, mujoco, spec, file_model, proprio_ids):
        """The model with a framepos sensor per tip (in the base body's frame) and a jointpos sensor per proprio
        joint, added in memory; refuses a result whose sizes differ from the file's."""
        tip_names = [f"{_SENSOR_PREFIX}tip/{t}" for t in self.tips]
        joint_names = [f"{_SENSOR_PREFIX}joint/{file_model.joint(j).name}" for j in proprio_ids]
        for name, tip in zip(tip_names, self.tips, strict=True):
            spec.add_sensor(name=name, type=mujoco.mjtSensor.mjSENS_FRAMEPOS, objtype=mujoco.mjtObj.mjOBJ_SITE,
                            objname=tip, reftype=mujoco.mjtObj.mjOBJ_XBODY, refname=self.base)
        for name, j in zip(joint_names, proprio_ids, strict=True):
            spec.add_sensor(name=name, type=mujoco.mjtSensor.mjSENS_JOINTPOS, objtype=mujoco.mjtObj.mjOBJ_JOINT,
                            objname=file_model.joint(j).name)
        try:
            model = spec.compile()
        except ValueError as exc:
            raise ValueError(f"mjcf: {self.path}: adding position sensors failed: {str(exc).splitlines()[0]}") from None
        for what in ("nq", "nv", "nu", "na", "nbody", "njnt", "nsite", "ntendon"):
            if getattr(model, what) != getattr(file_model, what):
                raise ValueError(f"mjcf: {self.path}: adding sensors changed {what}")
        for spec_bit in (mujoco.mjtState.mjSTATE_FULLPHYSICS, mujoco.mjtState.mjSTATE_INTEGRATION):
            if mujoco.mj_stateSize(model, spec_bit) != mujoco.mj_stateSize(file_model, spec_bit):
                raise ValueError(f"mjcf: {self.path}: adding sensors changed the state size")
        self._tip_columns = np.array([np.arange(3) + model.sensor(n).adr[0] for n in tip_names]).reshape(-1, 3)
        self._joint_columns = np.array([model.sensor(n).adr[0] for n in joint_names], dtype=np.int64)
        return model

    def _init_batch(self, batch: int, threads: int | None) -> None:
        mujoco = require_mujoco()
        check_int("batch", batch)
        self.batch = batch
        self.threads = threads if threads is not None else max(1, min(batch, os.cpu_count() or 1))
        # nthread=0 runs on the calling thread (no pool); a pool thread needs its own MjData.
        self._rollout = mujoco.rollout.Rollout(nthread=self.threads if self.threads > 1 else 0)
        self._datas = [mujoco.MjData(self.model) for _ in range(self.threads)]
        self._scratch = mujoco.MjData(self.model)
        self._models = [self.model] * batch
        self._sense_models = [self._sense_model] * batch
        self._state = np.tile(self._start_state, (batch, 1))  # (B, S)
        self._ctrl = np.tile(self._start_ctrl, (batch, 1))  # (B, nu)
        self._buffers: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._sense_out = np.empty((batch, 1, self.model.nsensordata))
        self._sensed: tuple[np.ndarray, np.ndarray] | None = None
        self.physics_steps = 0
        self.physics_seconds = 0.0
        self.sense_seconds = 0.0

    def with_batch(self, batch: int, *, threads: int | None = None) -> MujocoPlant:
        """A new plant of ``batch`` instances sharing this one's compiled model, names and start posture.

        Its instances start at the start posture (not yet reset); ``threads`` defaults as in the constructor.
        """
        new = copy.copy(self)
        new._init_batch(batch, threads if threads is not None else self._threads_arg)
        return new

    # --------------------------------------------------------------------------------------------- commanding
    def controls(self, commands) -> np.ndarray:
        """The ctrl vector :meth:`apply` sends for ``commands``: every actuator of the model, model order.

        Args:
            commands: (B, n) or (n,) command values (actuator lengths: radians for a joint servo).

        Returns:
            (B, nu) float64: the commands clipped to their range, the held actuators at their start command.
        """
        u = np.asarray(_as_array("commands", commands))
        if u.shape == (len(self.command_names),):
            u = np.broadcast_to(u, (self.batch, u.shape[0]))
        if u.shape != (self.batch, len(self.command_names)):
            raise ValueError(f"commands: expected shape ({self.batch}, {len(self.command_names)}) or "
                             f"({len(self.command_names)},), got {u.shape}")
        ctrl = np.tile(self._start_ctrl, (self.batch, 1))
        ctrl[:, self._command_ids] = np.clip(u, self.command_lower, self.command_upper)
        return ctrl

    def reset(self, commands) -> None:
        """Put every instance at the start posture with zero velocity and hold ``commands`` for :attr:`rest_s`.

        Position servos with a first-order filter start with their filter at the command, so the instances come
        to rest at the commanded posture (gravity and friction allowing).

        Args:
            commands: (B, n) or (n,) commands held while the instances come to rest, clipped to range.
        """
        ctrl = self.controls(commands)
        state = np.tile(self._start_state, (self.batch, 1))
        for adr, a in self._act_filter:
            state[:, self._act_offset + adr] = ctrl[:, a]
        for adr, length in self._act_integrator:
            state[:, self._act_offset + adr] = length
        self._state = state
        self._step(ctrl, _steps(self.rest_s, self.timestep), keep=False)

    def apply(self, commands, seconds: float) -> None:
        """Hold ``commands`` (clipped to range) for ``seconds``, stepping all instances in one rollout call.

        Each call starts the constraint solver's warm start from zero (as ``mujoco.rollout`` does, and as
        :meth:`integration_state` records), where a continuous ``mj_step`` loop carries it over; the solver
        converges either way, so :func:`replay` agrees to ~1e-16 m (measured on the fixtures and the Shadow hand).

        Args:
            commands: (B, n) or (n,) commands.
            seconds: how long to hold them, rounded to a whole number of physics steps (at least one).
        """
        if not (_is_number(seconds) and math.isfinite(seconds) and seconds > 0):
            raise ValueError(f"seconds: expected a finite positive number, got {seconds!r}")
        self._step(self.controls(commands), _steps(seconds, self.timestep))

    def _step(self, ctrl: np.ndarray, nstep: int, *, keep: bool = True) -> None:
        mujoco = require_mujoco()
        control, states = self._buffers.pop(nstep, (None, None)) if keep else (None, None)
        if control is None:
            control = np.empty((self.batch, nstep, self.model.nu))
            states = np.empty((self.batch, nstep, self._state.shape[1]))
        control[:] = ctrl[:, None, :]
        begin = time.perf_counter()
        self._rollout.rollout(self._models, self._datas, self._state, control,
                              control_spec=mujoco.mjtState.mjSTATE_CTRL, skip_checks=True, nstep=nstep, state=states)
        self.physics_seconds += time.perf_counter() - begin
        self.physics_steps += nstep
        self._state = states[:, -1].copy()
        self._ctrl = ctrl
        self._sensed = None
        if keep:
            self._buffers[nstep] = (control, states)  # most recently used last
            while len(self._buffers) > _BUFFERS_KEPT:
                self._buffers.pop(next(iter(self._buffers)))

    # ----------------------------------------------------------------------------------------------- sensing
    def sense(self) -> tuple[np.ndarray, np.ndarray]:
        """The instances' joint angles and fingertips now.

        Returns:
            proprio: (B, P) the ``proprio_names`` joints, radians (metres for a slide joint).
            tips: (B, F, 3) the tip sites in the base frame, metres, ``tips`` order.
        """
        if self._sensed is None:
            mujoco = require_mujoco()
            begin = time.perf_counter()
            self._rollout.rollout(self._sense_models, self._datas, self._state, None,
                                  control_spec=mujoco.mjtState.mjSTATE_CTRL, skip_checks=True, nstep=1,
                                  sensordata=self._sense_out)
            self.sense_seconds += time.perf_counter() - begin
            values = self._sense_out[:, 0]  # (B, nsensordata): sensors of the state before that (discarded) step
            self._sensed = values[:, self._joint_columns].copy(), values[:, self._tip_columns].copy()
        proprio, tips = self._sensed
        return proprio.copy(), tips.copy()

    def get_state(self) -> np.ndarray:
        """(B, S) a copy of every instance's full physics state (``mjSTATE_FULLPHYSICS``, rollout's initial_state)."""
        return self._state.copy()

    def set_state(self, state) -> None:
        """Set every instance's full physics state.

        Args:
            state: (B, S) or (S,) (broadcast to every instance), as :meth:`get_state` returns.
        """
        s = np.asarray(_as_array("state", state))
        size = self._state.shape[1]
        if s.shape == (size,):
            s = np.broadcast_to(s, (self.batch, size))
        if s.shape != (self.batch, size):
            raise ValueError(f"state: expected shape ({self.batch}, {size}) or ({size},), got {s.shape}")
        self._state = np.array(s, dtype=np.float64, order="C")
        self._sensed = None

    # ----------------------------------------------------------------------- ground truth (metrics, baselines)
    def _load(self, b: int):
        """Load instance ``b`` into the scratch MjData as rollout would start it (user inputs cleared)."""
        mujoco = require_mujoco()
        d = self._scratch
        mujoco.mj_resetData(self.model, d)
        mujoco.mj_setState(self.model, d, self._state[b], mujoco.mjtState.mjSTATE_FULLPHYSICS)
        d.ctrl[:] = self._ctrl[b]
        return d

    def site_jacobian(self) -> np.ndarray:
        """(B, F, 3, P) d tip (base frame, metres) / d proprio joint at the current states.

        Ground truth for baselines and metrics, never for learning; a Python loop over the instances.
        """
        mujoco = require_mujoco()
        m, base = self.model, self.model.body(self.base).id
        sites = [m.site(t).id for t in self.tips]
        dofs = [int(m.jnt_dofadr[m.joint(j).id]) for j in self.proprio_names]
        out = np.empty((self.batch, len(self.tips), 3, len(dofs)))
        jacp = np.empty((3, m.nv))
        for b in range(self.batch):
            d = self._load(b)
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            rotation = d.xmat[base].reshape(3, 3)  # base -> world
            for f, site in enumerate(sites):
                mujoco.mj_jacSite(m, d, jacp, None, site)
                out[b, f] = rotation.T @ jacp[:, dofs]  # the base does not move with joints below it
        return out

    def finger_contacts(self) -> np.ndarray:
        """(B, F) bool: True where finger f touches another finger in instance b now, a contact between a body of its
        chain (or below it) and one of another's that MuJoCo's collision detection reports at the current state.

        Ground truth for metrics (eval/plant_suite.py sorts its hidden targets by it); a Python loop over the
        instances.
        """
        mujoco = require_mujoco()
        m = self.model
        out = np.zeros((self.batch, len(self.tips)), dtype=bool)
        for b in range(self.batch):
            d = self._load(b)
            mujoco.mj_forward(m, d)
            if d.ncon == 0:
                continue
            fingers = self._body_finger[m.geom_bodyid[d.contact.geom[: d.ncon]]]  # (ncon, 2)
            between = (fingers >= 0).all(-1) & (fingers[:, 0] != fingers[:, 1])
            out[b, fingers[between].reshape(-1)] = True
        return out

    def integration_state(self) -> np.ndarray:
        """(B, S_int) each instance's ``mj_getState(model, data, mjSTATE_INTEGRATION)`` now, ctrl included.

        The state a fresh MjData of the file continues from exactly as the plant does (zero warm start, no applied
        forces, mocap and equality flags at their model defaults): what a trace records for :func:`replay`.
        """
        mujoco = require_mujoco()
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        out = np.empty((self.batch, mujoco.mj_stateSize(self.model, spec)))
        for b in range(self.batch):
            mujoco.mj_getState(self.model, self._load(b), out[b], spec)
        return out

    def __repr__(self) -> str:
        return (f"MujocoPlant({self.path.name!r}, batch={self.batch}, base={self.base!r}, tips={self.tips}, "
                f"commands={len(self.command_names)}, held={len(self.held_names)})")


def replay(path, initial_state, commands, physics_steps_per_command: int, tips, base: str) -> np.ndarray:
    """Re-run recorded commands with MuJoCo alone and return the fingertips after each command.

    A fresh MjData of the unmodified file is set to ``initial_state`` (``mj_setState``, ``mjSTATE_INTEGRATION``);
    for each row of ``commands``, ``ctrl`` is set to the row and ``mj_step`` runs ``physics_steps_per_command``
    times; the tips are then read at the state reached (``mj_kinematics``: the ``site_xpos`` that ``mj_step`` leaves
    describes the state before its last integration).

    Args:
        path: the MJCF file.
        initial_state: (S_int,) ``mjSTATE_INTEGRATION`` state, e.g. a row of :meth:`MujocoPlant.integration_state`.
        commands: (T, nu) ctrl rows, every actuator of the model in model order (:meth:`MujocoPlant.controls`).
        physics_steps_per_command: physics steps each row is held.
        tips: tip site names (list or comma string). base: the body whose frame the tips are reported in.

    Returns:
        (T, F, 3) the tip sites in the base frame after each row, metres.
    """
    mujoco = require_mujoco()
    check_int("physics_steps_per_command", physics_steps_per_command)
    path, _, model, _ = _compile_file(path)
    tip_names = _parse_tips(tips, model)
    bodies = _names(model, "body", model.nbody)
    if base not in bodies:
        raise ValueError(f"base: no body {base!r}; {suggest(str(base), bodies, what='bodies')}")
    size = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_INTEGRATION)
    state = np.asarray(_as_array("initial_state", initial_state))
    if state.shape != (size,):
        raise ValueError(f"initial_state: expected shape ({size},), got {state.shape}")
    rows = np.asarray(_as_array("commands", commands))
    if rows.ndim != 2 or rows.shape[1] != model.nu:
        raise ValueError(f"commands: expected shape (T, {model.nu}), got {rows.shape}")
    data = mujoco.MjData(model)
    mujoco.mj_setState(model, data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
    sites = [model.site(t).id for t in tip_names]
    base_id = model.body(base).id
    out = np.empty((rows.shape[0], len(sites), 3))
    for t, row in enumerate(rows):
        data.ctrl[:] = row
        for _ in range(physics_steps_per_command):
            mujoco.mj_step(model, data)
        mujoco.mj_kinematics(model, data)
        out[t] = (data.site_xpos[sites] - data.xpos[base_id]) @ data.xmat[base_id].reshape(3, 3)  # R^T (x - x_b)
    return out


# ------------------------------------------------------------------------------------------------------ helpers
def _is_number(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def _as_array(name: str, value) -> np.ndarray:
    """``value`` as a finite float64 array."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, RuntimeError) as exc:  # RuntimeError: a torch tensor that requires grad
        raise ValueError(f"{name}: expected real numbers, got {type(value).__name__}") from exc
    if not np.isfinite(a).all():
        raise ValueError(f"{name}: expected finite values, got {int((~np.isfinite(a)).sum())} NaN/inf entries")
    return a


def _steps(seconds: float, timestep: float) -> int:
    """Whole physics steps in ``seconds`` (rounded half up, at least one)."""
    return max(1, math.floor(round(seconds / timestep, 9) + 0.5))


def _actuator_range(m, a: int, coefs: dict[int, float]) -> tuple[float, float]:
    """Actuator ``a``'s ctrlrange; without one, the length range its joints' ranges allow (±inf if unknown)."""
    if m.actuator_ctrllimited[a]:
        return float(m.actuator_ctrlrange[a, 0]), float(m.actuator_ctrlrange[a, 1])
    if not coefs or not all(m.jnt_limited[j] for j in coefs):
        return -math.inf, math.inf
    ends = [sorted((c * m.jnt_range[j, 0], c * m.jnt_range[j, 1])) for j, c in coefs.items()]
    return float(sum(e[0] for e in ends)), float(sum(e[1] for e in ends))


def _start_qpos(mujoco, m, start: dict | None) -> np.ndarray:
    """The start posture (nq,): ``start`` (degrees / metres by joint name) over the keyframe ``home``, else
    START_DEG by joint name, else mid-range (qpos0 for a joint without a range)."""
    home = [k for k in range(m.nkey) if m.key(k).name == "home"]
    hinge, slide = int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)
    if home:
        qpos = np.array(m.key_qpos[home[0]])
    else:
        qpos = np.array(m.qpos0)
        for j in range(m.njnt):
            adr, lo, hi = int(m.jnt_qposadr[j]), *m.jnt_range[j]
            name = m.joint(j).name
            if m.jnt_type[j] == hinge and name in START_DEG:
                qpos[adr] = math.radians(START_DEG[name])
                if m.jnt_limited[j]:
                    qpos[adr] = min(max(qpos[adr], lo), hi)
            elif m.jnt_type[j] in (hinge, slide) and m.jnt_limited[j]:
                qpos[adr] = 0.5 * (lo + hi)
    if start is None:
        return qpos
    if not isinstance(start, dict):
        raise ValueError(f"start: expected {{joint name: degrees}}, got {type(start).__name__}")
    joints = _names(m, "joint", m.njnt)
    for name, value in start.items():
        if name not in joints:
            actuators = _names(m, "actuator", m.nu)
            if name in actuators:
                raise ValueError(f"start: {name!r} is an actuator; the start posture is given by joint angles "
                                 f"(JOINT=DEG; {suggest(str(name), joints, what='joints')})")
            raise ValueError(f"start: {name!r} is neither a joint nor an actuator of this model; "
                             f"{suggest(str(name), joints + actuators, what='names')}")
        j = m.joint(name).id
        if m.jnt_type[j] not in (hinge, slide):
            raise ValueError(f"start: joint {name!r} is a ball or free joint; only hinge and slide joints can be set")
        if not (_is_number(value) and math.isfinite(value)):
            raise ValueError(f"start: {name}: expected a finite number, got {value!r}")
        q = math.radians(value) if m.jnt_type[j] == hinge else float(value)
        lo, hi = m.jnt_range[j]
        if m.jnt_limited[j] and not lo - 1e-9 <= q <= hi + 1e-9:
            unit, scale = ("deg", 180 / math.pi) if m.jnt_type[j] == hinge else ("m", 1.0)
            raise ValueError(f"start: {name}={value} {unit} is outside its range "
                             f"[{lo * scale:.6g}, {hi * scale:.6g}] {unit}")
        qpos[int(m.jnt_qposadr[j])] = q
    return qpos


def _sensor_only(mujoco, model):
    """A copy of ``model`` for sensing: position sensors on, the dynamics off (its step's result is discarded)."""
    sense = copy.copy(model)
    off = 0
    for flag in ("mjDSBL_CONSTRAINT", "mjDSBL_CONTACT", "mjDSBL_ACTUATION", "mjDSBL_PASSIVE", "mjDSBL_SPRING",
                 "mjDSBL_DAMPER", "mjDSBL_GRAVITY", "mjDSBL_WARMSTART"):
        off |= int(getattr(mujoco.mjtDisableBit, flag, 0))
    sense.opt.disableflags = (int(sense.opt.disableflags) | off) & ~int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
    return sense
