"""Perturbations of the reaching loop: small objects that :func:`cortex_ik.reach.rollout` composes.

Each perturbation answers the loop's questions through hooks of :class:`Perturbation`, every one a no-op unless a
subclass overrides it, as mink's tasks and limits answer its solver; the loop calls the hooks and never asks
what a perturbation is, so a new one is just a class:

* **plant changes** — :meth:`Perturbation.modify_plant`: :class:`Tool` (a rigid tool fixed to a tip link: its end is
  what vision sees and what must reach the target) and :class:`Growth` (every phalanx longer or shorter). The
  network is not re-learned: the controller keeps the map it learned on the bare finger.
* **joint locks and kicks** — :meth:`Perturbation.bounds` (the per-item joint bounds in force) and
  :meth:`Perturbation.event`, on the loop's :class:`LoopState`: :class:`Clamp` (a joint locked at its start angle
  or a given one for the whole reach), :class:`Jam` (locked where it is at a given time), :class:`Push` (a joint
  displaced at a given time).
* **imperfect vision** — :meth:`Perturbation.sensing` (how late and how noisy vision reports the fingertip, which
  the loop's :class:`Vision` realises and its filter knows), :meth:`Perturbation.observe` (a distortion of each
  sample that the controller does not know) and :meth:`Perturbation.difference` (the seen difference vector):
  :class:`Delay` (the fingertip as it was some milliseconds ago), :class:`Noise` (Gaussian, per axis and per
  control step), :class:`Rotate` (the sensed displacement turned about the base's x axis, as through a prism).
* **target schedules** — :meth:`Perturbation.target`: :class:`TargetJump` (a double step) and
  :class:`TargetSchedule` (a target per control step: a path fed forward, :func:`cortex_ik.tracking.track`).
* **in a command plant** (:func:`cortex_ik.plant_reach.reach_plant`, which moves commands, not joints) — only the
  perturbations whose :attr:`Perturbation.on_plant` is true (``Clamp``, ``Delay``, ``Noise``, ``Rotate``,
  ``TargetJump`` and the plant loop's ``PathTarget``); there :meth:`Perturbation.command_bounds` locks a command
  (``Clamp``) and :meth:`Perturbation.feedforward` adds a path's velocity to the command (``PathTarget``).

With delayed or noisy vision the controller does not trust each sample: an efference copy of every joint
command, mapped through the controller's own forward model (G⁺ for the learned map, J for the baselines,
:func:`cortex_ik.controllers.forward_model`), carries the last seen fingertip forward to now (a Smith predictor),
and a fixed-gain filter fuses that prediction with the new sample (:class:`Vision`). Without a
:meth:`Perturbation.sensing` answer the loop reads the fingertip as it is (through any :meth:`Perturbation.observe`),
bit for bit the unperturbed loop.

Joints are named as the URDF names them; for a hand, tools attach to a named tip (``Tool(offset, tip="rh_fftip")``).
Bad arguments raise ``ValueError`` naming them.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import torch

from cortex_ik._validate import as_float_tensor, check_finite, check_int, check_interval, check_positive, suggest

__all__ = [
    "Perturbation",
    "LoopState",
    "Sensing",
    "Clamp",
    "Jam",
    "Push",
    "Tool",
    "Growth",
    "Delay",
    "Noise",
    "Rotate",
    "TargetJump",
    "TargetSchedule",
    "Vision",
    "apply_plant_changes",
    "joint_slot",
    "PROCESS_NOISE_MM",
]

#: Assumed error of the efference-copy prediction per control step, mm (the process noise of the fusion filter):
#: the learned forward model is a few per cent off the true Jacobian, at up to ~0.2 mm of fingertip motion a step.
PROCESS_NOISE_MM = 0.01


@dataclass
class LoopState:
    """What the loop knows at step ``k`` (time ``t``): postures, true fingertips, per-item joint bounds, target.

    Attributes:
        q: (B, *C, n) joint angles, rad. x: (B, *C, 3) true fingertips, metres.
        lower, upper: (B, *C, n) the joint bounds in force for each item: the plant's limits, narrowed by the
            :meth:`Perturbation.bounds` hooks from the step they first constrain the joints on.
        target: (B, *C, 3) the current target, metres.
        plant: the plant the loop moves. dt: the loop's step, s.
        changed: set by a hook that moved ``q`` (a kick): the loop then recomputes ``x``.
    """

    q: torch.Tensor
    x: torch.Tensor
    lower: torch.Tensor
    upper: torch.Tensor
    target: torch.Tensor
    plant: object = None
    dt: float = 0.005
    k: int = 0
    t: float = 0.0
    changed: bool = field(default=False)  # a kick moved q: the loop recomputes x


@dataclass(frozen=True)
class Sensing:
    """How a perturbation degrades vision, as the loop's :class:`Vision` realises it and its filter knows it.

    The loop sums the latencies, adds the noise variances, seeds the noise with the first seed given, and trusts
    each sample as it comes (no efference copy) if any perturbation asks it to.
    """

    latency_s: float = 0.0  # vision reports the fingertip this long ago, s
    noise_mm: float = 0.0  # standard deviation of the per-axis Gaussian noise on each sample, mm
    seed: int | None = None  # seeds that noise
    efference: bool = True  # False: the controller trusts each sample as it comes (the plain feedback loop)


class Perturbation:
    """A change to the reaching loop; every hook is a no-op unless a subclass overrides it.

    :func:`cortex_ik.reach.rollout` calls the hooks, in the order of the perturbation list, at these points:

    * :meth:`modify_plant` once, before the loop (:func:`apply_plant_changes`), and :meth:`sensing` once at its start;
    * :meth:`start` once before the first step (where per-reach state is reset: one object serves many reaches);
    * at every step: :meth:`bounds`, then :meth:`event`, then :meth:`target`; the plan then acts on what vision
      reports, distorted by :meth:`observe`, as the difference vector :meth:`difference` makes of it.

    A hook sees the loop through its :class:`LoopState`. Only :meth:`start` and :meth:`event` write to it (a new
    ``state.q``, then ``state.changed``); the others return new tensors and leave the ones they are given alone.
    """

    #: What the perturbation acts on: "plant", "joint", "sensing" or "target" (a label for reports; the loop reads
    #: the hooks, never the label).
    kind = "plant"
    #: Whether it has a meaning in a command plant's loop (:func:`cortex_ik.plant_reach.reach_plant`), which moves
    #: commands and senses a physical plant: there the loop refuses a perturbation that does not say so.
    on_plant = False

    def modify_plant(self, plant):
        """The plant the loop moves (default: unchanged)."""
        return plant

    def start(self, state: LoopState) -> None:
        """Called once before the first step; may move ``state.q`` (then set ``state.changed``)."""

    def bounds(self, state: LoopState) -> tuple[torch.Tensor, torch.Tensor] | None:
        """The joint bounds this perturbation allows at this step: (lower, upper), each (B, *C, n) rad, or None.

        None (the default): it does not constrain the joints. The loop intersects every answer with the others and
        with the plant's limits (``state.lower``/``state.upper`` hold the bounds in force so far); while no
        perturbation answers, the loop bounds every item by the plant's limits alone.
        """
        return None

    def event(self, state: LoopState) -> None:
        """Called at every step before the plan; a kick writes a new ``state.q`` and sets ``state.changed``."""

    def target(self, state: LoopState) -> torch.Tensor | None:
        """The target at this step, (B, *C, 3) metres (None: unchanged)."""
        return None

    def sensing(self) -> Sensing | None:
        """How this perturbation delays or blurs vision (None, the default: it does not).

        Any answer makes the loop see through its :class:`Vision` (the efference-copy filter) instead of reading
        the fingertip as it is.
        """
        return None

    def observe(self, state: LoopState, x: torch.Tensor) -> torch.Tensor:
        """What vision reports of a fingertip sample ``x`` (B, *C, 3), metres (default: ``x`` itself).

        A distortion the controller does not know of (a bias, a scale); it acts on each sample as it reaches the
        controller, after the delay and before the noise of :meth:`sensing`.
        """
        return x

    def difference(self, state: LoopState, error: torch.Tensor) -> torch.Tensor:
        """The spatial difference vector the controller acts on, given the seen one ``error`` (B, *C, 3) = target −
        seen fingertip, metres (default: ``error`` itself)."""
        return error

    def command_bounds(self, plant, commands: torch.Tensor, lower: torch.Tensor, upper: torch.Tensor) -> None:
        """In a command plant, before its loop: narrow the (B, F, U) command bounds ``lower``/``upper`` in place and
        move the start ``commands`` (B, F, U) into them (default: no-op)."""

    def feedforward(self, state: LoopState) -> torch.Tensor | None:
        """A spatial velocity (B, *C, 3), m/s, that a command plant's loop adds to its command at this step (None,
        the default: none); a target that moves along a path feeds its velocity forward this way."""
        return None

    def describe(self) -> str:
        return type(self).__name__.lower()


def joint_slot(plant, joint: str) -> tuple[int, ...]:
    """Index of a joint in the plant's posture: (j,) for a finger, (f, j) for a hand.

    Raises:
        ValueError: the joint is not an actuated joint of the plant (close names suggested).
    """
    fingers = getattr(plant, "fingers", None)
    names = [n for f in (fingers or [plant]) for n in f.joint_names]
    if joint not in names:
        raise ValueError(f"clamp: {joint!r} is not an actuated joint of this robot "
                         f"({suggest(joint, names, what='joints')})")
    if fingers is None:
        return (plant.joint_names.index(joint),)
    for i, f in enumerate(fingers):
        if joint in f.joint_names:
            return (i, f.joint_names.index(joint))
    raise AssertionError("unreachable")


def _limits_deg(plant, slot) -> tuple[float, float]:
    return math.degrees(float(plant.lower[slot])), math.degrees(float(plant.upper[slot]))


def _check_time(name: str, value: float) -> float:
    check_positive(name, value, allow_zero=True)
    return float(value)


def _check_real(name: str, value: float) -> float:
    """A finite real number (not ``bool``), as a float."""
    check_interval(name, value, -math.inf, math.inf, open_low=True, open_high=True)
    return float(value)


def _locked(state: LoopState, slot: tuple) -> tuple[torch.Tensor, torch.Tensor]:
    """The bounds in force with the joint at ``slot`` locked where it is now: (lower, upper), (B, *C, n)."""
    lower, upper = state.lower.clone(), state.upper.clone()
    lower[slot] = state.q[slot]
    upper[slot] = state.q[slot]
    return lower, upper


class Clamp(Perturbation):
    """A joint locked for the whole reach: at its start angle, or at ``deg`` (the start posture then has it there).

    Raises:
        ValueError (when the loop starts): an unknown joint, or ``deg`` outside the joint's limits.
    """

    kind = "joint"
    on_plant = True

    def __init__(self, joint: str, deg: float | None = None):
        if not isinstance(joint, str) or not joint:
            raise ValueError(f"clamp: expected a joint name, got {joint!r}")
        self.joint, self.deg = joint, None if deg is None else _check_real("clamp", deg)
        self._bounds = None

    def check(self, plant) -> tuple[int, ...]:
        slot = joint_slot(plant, self.joint)
        if self.deg is not None:
            lo, hi = _limits_deg(plant, slot)
            if not lo - 1e-9 <= self.deg <= hi + 1e-9:
                raise ValueError(f"clamp: {self.joint} = {self.deg:g}° is outside its limits [{lo:g}°, {hi:g}°]")
        return slot

    def start(self, state: LoopState) -> None:
        slot = (...,) + self.check(state.plant)
        if self.deg is not None:
            state.q[slot] = math.radians(self.deg)
            state.changed = True
        self._bounds = _locked(state, slot)

    def bounds(self, state: LoopState) -> tuple[torch.Tensor, torch.Tensor]:
        return self._bounds

    def command_bounds(self, plant, commands: torch.Tensor, lower: torch.Tensor, upper: torch.Tensor) -> None:
        """In a command plant ``joint`` names a command: it is locked at its start, or at ``deg``.

        Raises:
            ValueError: a command the plant does not have, or ``deg`` outside its range.
        """
        if self.joint not in plant.command_names:
            raise ValueError(f"clamp: {self.joint!r} is not a command of this plant "
                             f"({suggest(self.joint, plant.command_names, what='commands')})")
        flat = torch.zeros(plant.n_commands, dtype=torch.bool)
        flat[plant.command_names.index(self.joint)] = True
        own = plant.pack_commands(flat.to(commands.dtype)).bool()  # (F, U): the clamped command's slot
        slot = own.expand_as(commands)
        if self.deg is not None:
            value = math.radians(self.deg)
            lo, hi = float(plant.command_lower[own][0]), float(plant.command_upper[own][0])
            if not lo - 1e-9 <= value <= hi + 1e-9:
                raise ValueError(f"clamp: {self.joint} = {self.deg:g}° is outside its command range "
                                 f"[{math.degrees(lo):g}°, {math.degrees(hi):g}°]")
            commands[slot] = value
        lower[slot] = commands[slot]
        upper[slot] = commands[slot]

    def describe(self) -> str:
        return f"{self.joint} clamped" + ("" if self.deg is None else f" at {self.deg:g}°")


class Jam(Perturbation):
    """A joint that jams at time ``at_s``: locked where it is from then on."""

    kind = "joint"

    def __init__(self, joint: str, at_s: float = 0.2):
        self.joint, self.at_s = joint, _check_time("at_s", at_s)
        self._slot = self._bounds = None

    def start(self, state: LoopState) -> None:
        self._slot = (...,) + joint_slot(state.plant, self.joint)
        self._bounds = None

    def bounds(self, state: LoopState) -> tuple[torch.Tensor, torch.Tensor] | None:
        if self._bounds is None and state.t <= self.at_s < state.t + state.dt:
            self._bounds = _locked(state, self._slot)
        return self._bounds

    def describe(self) -> str:
        return f"{self.joint} jams at {self.at_s * 1000:g} ms"


class Push(Perturbation):
    """A joint displaced by ``rad`` at time ``at_s`` (an external push; kept inside the bounds)."""

    kind = "joint"

    def __init__(self, joint: str, rad: float = 0.15, at_s: float = 0.2):
        self.joint, self.rad, self.at_s = joint, _check_real("push", rad), _check_time("at_s", at_s)
        self._slot = None

    def start(self, state: LoopState) -> None:
        self._slot = (...,) + joint_slot(state.plant, self.joint)

    def event(self, state: LoopState) -> None:
        if state.t <= self.at_s < state.t + state.dt:
            q = state.q.clone()
            q[self._slot] = q[self._slot] + self.rad
            state.q = torch.maximum(torch.minimum(q, state.upper), state.lower)
            state.changed = True

    def describe(self) -> str:
        return f"{self.joint} pushed {self.rad:+g} rad at {self.at_s * 1000:g} ms"


def _parse_offset(offset) -> torch.Tensor:
    t = torch.as_tensor(offset, dtype=torch.float64).reshape(-1) if not isinstance(offset, str) else None
    if t is None or t.numel() != 3 or not bool(torch.isfinite(t).all()):
        raise ValueError(f"tool: expected an offset of 3 finite numbers (metres, tip link frame), got {offset!r}")
    return t


class Tool(Perturbation):
    """A rigid tool fixed to a tip link, its end ``offset`` (3,) metres from the tip in the tip link's frame.

    For a hand, ``tip`` names the fingertip it is fixed to (default: the only one).
    """

    kind = "plant"

    def __init__(self, offset, tip: str | None = None):
        self.offset, self.tip = _parse_offset(offset), tip

    def modify_plant(self, plant):
        fingers = getattr(plant, "fingers", None)
        if fingers is None:
            if self.tip is not None and self.tip != plant.tip:
                raise ValueError(f"tool: tip {self.tip!r} is not this finger's ({plant.tip!r})")
            out = copy.deepcopy(plant)
            _extend_tip(out, 0, self.offset)
            return out
        if self.tip is None and len(plant.tips) > 1:
            raise ValueError(f"tool: name the tip it is fixed to ({', '.join(plant.tips)}), e.g. TIP:DX,DY,DZ")
        tip = self.tip or plant.tips[0]
        if tip not in plant.tips:
            raise ValueError(f"tool: {tip!r} is not a fingertip of this hand ({', '.join(plant.tips)})")
        out = copy.deepcopy(plant)
        f = plant.tips.index(tip)
        _extend_tip(out.fingers[f], 0, self.offset)
        _extend_tip(out, f, self.offset)
        return out

    def describe(self) -> str:
        return f"tool {self.offset.norm().item() * 1000:g} mm" + (f" on {self.tip}" if self.tip else "")


def _extend_tip(plant, chain: int, offset: torch.Tensor) -> None:
    """Move chain ``chain``'s tip point by ``offset`` in its tip frame: t_tip ← t_tip + R_tip · offset."""
    geo = plant.geometry
    with torch.no_grad():
        r = geo.rot[chain, -1]  # (3, 3)
        geo.pos[chain, -1] += r @ offset.to(r)
    plant.fast = True  # the tool lives in the closed-form geometry, not in pytorch_kinematics' chain


class Growth(Perturbation):
    """Every phalanx ``factor`` times its length: each offset after the first joint, the tip's included."""

    kind = "plant"

    def __init__(self, factor: float):
        check_positive("factor", factor)
        self.factor = float(factor)

    def modify_plant(self, plant):
        out = copy.deepcopy(plant)
        for p in [out, *getattr(out, "fingers", [])]:
            with torch.no_grad():
                p.geometry.pos[:, 1:] *= self.factor
            p.fast = True
        return out

    def describe(self) -> str:
        return f"growth {100 * (self.factor - 1):+g} %"


class Delay(Perturbation):
    """Vision reports the fingertip as it was ``ms`` milliseconds ago.

    With ``efference=False`` the controller trusts each delayed sample as it comes (the plain feedback loop).
    """

    kind = "sensing"
    on_plant = True

    def __init__(self, ms: float, *, efference: bool = True):
        self.ms = _check_time("delay", ms)
        self.efference = bool(efference)

    def sensing(self) -> Sensing:
        return Sensing(latency_s=self.ms / 1000.0, efference=self.efference)

    def describe(self) -> str:
        return f"delay {self.ms:g} ms"


class Noise(Perturbation):
    """Gaussian noise of ``mm`` standard deviation, per axis and per control step, on the sensed fingertip.

    With ``efference=False`` the controller trusts each noisy sample as it comes (the plain feedback loop).
    """

    kind = "sensing"
    on_plant = True

    def __init__(self, mm: float, seed: int = 0, *, efference: bool = True):
        check_positive("noise", mm, allow_zero=True)
        check_int("seed", seed, minimum=0)
        self.mm, self.seed, self.efference = float(mm), int(seed), bool(efference)

    def sensing(self) -> Sensing:
        return Sensing(noise_mm=self.mm, seed=self.seed, efference=self.efference)

    def describe(self) -> str:
        return f"noise {self.mm:g} mm"


class Rotate(Perturbation):
    """The sensed displacement (target − fingertip) rotated by ``deg`` about the base frame's x axis."""

    kind = "sensing"
    on_plant = True

    def __init__(self, deg: float):
        self.deg = _check_real("rotate", deg)
        self._matrix = None

    def matrix(self, dtype, device) -> torch.Tensor:
        """R (3, 3), the rotation about x by ``deg``."""
        a = math.radians(self.deg)
        c, s = math.cos(a), math.sin(a)
        return torch.tensor([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]], dtype=dtype, device=device)

    def difference(self, state: LoopState, error: torch.Tensor) -> torch.Tensor:
        m = self._matrix
        if m is None or m.dtype != error.dtype or m.device != error.device:
            m = self._matrix = self.matrix(error.dtype, error.device)  # built once, not at every step
        return error @ m.T  # (B, *C, 3): R · error

    def describe(self) -> str:
        return f"rotation {self.deg:g}°"


class TargetJump(Perturbation):
    """A double step: at ``at_s`` the target jumps to ``target`` ((3,), or one per item)."""

    kind = "target"
    on_plant = True

    def __init__(self, target, at_s: float):
        self.new = torch.as_tensor(target, dtype=torch.float64)
        if self.new.shape[-1:] != (3,) or not bool(torch.isfinite(self.new).all()):
            raise ValueError(f"jump: expected finite targets of shape (..., 3), got {tuple(self.new.shape)}")
        self.at_s = _check_time("at_s", at_s)

    def target(self, state: LoopState) -> torch.Tensor | None:
        if state.t + 1e-12 >= self.at_s:
            return self.new.to(state.target).expand_as(state.target)
        return None

    def describe(self) -> str:
        return f"target jump at {self.at_s * 1000:g} ms"


class TargetSchedule(Perturbation):
    """A target for every step of the loop: ``targets`` (K, B, *C, 3) or (K, *C, 3), metres.

    Step k aims at ``targets[k]`` (the last one from step K on). :func:`cortex_ik.tracking.track` feeds a path
    forward this way: each step aims at where the path will be at the step's end.

    Raises:
        ValueError: no targets, a last axis other than 3, or a non-finite target.
    """

    kind = "target"

    def __init__(self, targets):
        targets = as_float_tensor("targets", targets)
        if targets.ndim < 2 or targets.shape[-1] != 3 or targets.shape[0] == 0:
            raise ValueError(f"targets: expected a schedule of shape (K, ..., 3), K >= 1, got {tuple(targets.shape)}")
        check_finite("targets", targets)
        self.targets = targets

    def target(self, state: LoopState) -> torch.Tensor:
        new = self.targets[min(state.k, self.targets.shape[0] - 1)]
        return new.to(state.target).expand_as(state.target)

    def describe(self) -> str:
        return f"target schedule of {self.targets.shape[0]} steps"


def apply_plant_changes(plant, perturbations) -> object:
    """The plant with every plant change applied (a copy; the caller's plant is never modified)."""
    for p in perturbations:
        plant = p.modify_plant(plant)
    return plant


class Vision:
    """What the controller believes the fingertip is: delayed, noisy samples fused with an efference copy.

    Args:
        delay_steps: D, vision reports x(t − D·dt).
        noise_m: standard deviation of the per-axis sample noise, metres.
        generator: seeds the noise.
        forward_model: (q, dq) → predicted fingertip displacement (the controller's own forward model); None: no
            efference copy, the estimate is each (delayed, noisy) sample itself.
        gain: the fusion gain K in (0, 1]; None: 1 without noise (a pure Smith predictor), else the steady-state
            Kalman gain of a random walk with :data:`PROCESS_NOISE_MM` per step observed through that noise.
        observe: x (B, *C, 3) → the sample vision reports of it, a distortion the filter does not know (the
            perturbations' :meth:`Perturbation.observe` hooks), applied after the delay and before the noise;
            None: none.

    Each step: the delayed sample y, carried to now by the efference displacements of the last D steps,
    z = y + Σ A(θ_i) Δθ_i, is fused with the prediction p = x̂ + A(θ) Δθ: x̂ ← p + K (z − p).
    """

    def __init__(self, x0: torch.Tensor, *, delay_steps: int, noise_m: float, generator: torch.Generator | None,
                 forward_model, gain: float | None = None, observe=None):
        self.delay_steps, self.noise_m, self.generator = int(delay_steps), float(noise_m), generator
        self.forward_model, self.observe = forward_model, observe
        if gain is None:
            if noise_m > 0:
                q_var, r_var = (PROCESS_NOISE_MM * 1e-3) ** 2, noise_m**2
                gain = (-q_var + math.sqrt(q_var * q_var + 4.0 * q_var * r_var)) / (2.0 * r_var)
            else:
                gain = 1.0
        self.gain = float(gain)
        self.history = [x0]  # true fingertips, oldest first (at most D + 1 kept)
        self.efference = []  # the last D efference displacements
        self.estimate = self._sample()

    def _sample(self) -> torch.Tensor:
        """The oldest kept true fingertip (D steps ago), as vision reports it, with the sample noise."""
        seen = self.history[0] if self.observe is None else self.observe(self.history[0])
        if self.noise_m > 0:
            noise = torch.randn(seen.shape, generator=self.generator, dtype=seen.dtype, device="cpu")
            seen = seen + self.noise_m * noise.to(seen.device)
        return seen

    def update(self, q: torch.Tensor, dq: torch.Tensor, x_next: torch.Tensor) -> torch.Tensor:
        """After a step θ → θ + Δθ that moved the true fingertip to ``x_next``: the new estimate x̂ (B, *C, 3)."""
        self.history.append(x_next)
        if len(self.history) > self.delay_steps + 1:
            self.history.pop(0)
        if self.forward_model is None:
            self.estimate = self._sample()
            return self.estimate
        moved = self.forward_model(q, dq)  # (B, *C, 3) the efference copy through the forward model
        self.efference.append(moved)
        if len(self.efference) > self.delay_steps:
            self.efference.pop(0)
        y = self._sample()
        carried = sum(self.efference[len(self.efference) - min(len(self.history) - 1, self.delay_steps):],
                      torch.zeros_like(y))
        z = y + carried
        predicted = self.estimate + moved
        self.estimate = predicted + self.gain * (z - predicted)
        return self.estimate

    def reset_truth(self, x: torch.Tensor) -> None:
        """A kick moved the true fingertip: vision will see it (after the delay); the estimate learns it from there."""
        self.history[-1] = x
