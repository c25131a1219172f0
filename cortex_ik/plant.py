"""Plants: what the loop learns and drives, known only through the commands it takes and what it senses.

A *plant* (DESIGN.md, "Plants") is a batch of B identical robots. It has named commands with ranges and a start
command, and tips. ``reset(commands)`` brings every instance to rest at those commands, ``apply(commands, seconds)``
holds them that long, and ``sense()`` returns the proprioception (B, P) (joint angles, passive ones included) and
the tips (B, F, 3), metres. Three kinds share this seam:

* :class:`KinematicPlant`: the URDF :class:`~cortex_ik.hand.Hand` of the kinematic pipeline. Its commands are its
  joint angles and it moves instantly; it also has a *model* (``fk``, ``jacobian``) that only the URDF baselines and
  metrics may ask for.
* :class:`cortex_ik.mujoco_plant.MujocoPlant`: any MJCF with position actuators, stepped by ``mujoco.rollout``.
* a *user plant*: a Python file with ``make_plant(batch)`` (:func:`load_user_plant`), e.g. a real robot.

:class:`Plant` wraps any of them for the torch side. It checks what the plant returns (shapes, NaN), assigns
every command and sensed joint to a finger, and lays them out padded per finger, the way the hand networks want:
commands (B, F, U) and proprioception (B, F, P_f), each finger's real slots first (``command_mask``,
``proprio_mask``). The DIRECT network of a plant maps a fingertip displacement to a command change,
G(θ): Δx → Δu, with θ the finger's sensed joints (:class:`~cortex_ik.direct.DirectNet` with an ``output_mask``).

A command that moves the tips of two fingers (a wrist or an arm shared by the fingers) is refused: the per-finger
networks would each claim it. Choose a base below it (MuJoCo's ``base``), or hold it.
"""

from __future__ import annotations

import hashlib
import importlib.util
import sys
from pathlib import Path

import numpy as np
import torch

from cortex_ik._validate import check_int

__all__ = ["Plant", "KinematicPlant", "load_user_plant", "make_plant", "file_sha256", "plant_record",
           "check_plant_record", "PLANT_KINDS"]

#: Plant kinds, as metrics.json and the checkpoint record them.
PLANT_KINDS = ("urdf", "mujoco", "user")


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes, hex."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _names(value, what: str) -> list[str]:
    try:
        names = [str(n) for n in value]
    except TypeError as exc:
        raise ValueError(f"plant: {what} must be a list of names, got {type(value).__name__}") from exc
    if not names or len(set(names)) != len(names):
        raise ValueError(f"plant: {what} must be a non-empty list of distinct names, got {names!r}")
    return names


def _vector(value, n: int, what: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"plant: {what} must be {n} numbers, got {value!r}") from exc
    if arr.shape != (n,) or not np.isfinite(arr).all():
        raise ValueError(f"plant: {what} must be {n} finite numbers, got shape {arr.shape}")
    return arr


def _assignment(value, n: int, n_fingers: int, what: str) -> np.ndarray:
    if value is None:
        if n_fingers != 1:
            raise ValueError(f"plant: {what} is needed for a plant of {n_fingers} tips (the finger index of each)")
        return np.zeros(n, dtype=np.int64)
    arr = np.asarray(value).reshape(-1)
    if arr.shape != (n,) or not np.issubdtype(arr.dtype, np.integer) or arr.min() < 0 or arr.max() >= n_fingers:
        raise ValueError(f"plant: {what} must be {n} finger indices in [0, {n_fingers}), got {value!r}")
    return arr.astype(np.int64)


class Plant:
    """The torch side of a plant: checked, padded per finger, batched (see the module docstring).

    Args:
        raw: the plant object (:class:`KinematicPlant`, a MuJoCo plant or a user plant).
        kind: ``"urdf"``, ``"mujoco"`` or ``"user"``.
        rebuild: ``batch -> raw plant`` of another batch size (for :meth:`with_batch`); default ``raw.with_batch``.
        dtype, device: of every tensor it returns.

    Attributes:
        tips: F tip names. command_names: n commands. proprio_names: P sensed joints.
        command_lower, command_upper, start: (F, U) padded command ranges and start commands (padding 0).
        command_mask: (F, U) bool. proprio_mask: (F, W) bool. proprio_lower, proprio_upper: (F, W) ranges of the
            sensed joints (the plant's own, else surveyed by :meth:`survey_proprio`).
        finger_command_names: per finger, its commands' names.

    Raises:
        ValueError: a plant whose attributes are missing or inconsistent.
    """

    def __init__(self, raw, kind: str, *, rebuild=None, dtype=torch.float64, device=None):
        if kind not in PLANT_KINDS:
            raise ValueError(f"plant: kind must be one of {', '.join(PLANT_KINDS)}, got {kind!r}")
        missing = [a for a in ("command_names", "command_lower", "command_upper", "start", "tips", "reset", "apply",
                               "sense") if not hasattr(raw, a)]
        if missing:
            raise ValueError(f"plant: {type(raw).__name__} lacks {', '.join(missing)} (see DESIGN.md, 'Plants')")
        self.raw, self.kind = raw, kind
        self._rebuild = rebuild
        #: What was sensed once for the model and start alone, whatever the batch (e.g. the posture memory of
        #: :func:`cortex_ik.plant_reach.plant_posture_memory`): shared by every :meth:`with_batch` copy.
        self.memo: dict = {}
        self.dtype, self.device = dtype, torch.device(device) if device is not None else torch.device("cpu")
        self.tips = _names(raw.tips, "tips")
        self.command_names = _names(raw.command_names, "command_names")
        n, f = len(self.command_names), len(self.tips)
        lower = _vector(raw.command_lower, n, "command_lower")
        upper = _vector(raw.command_upper, n, "command_upper")
        start = _vector(raw.start, n, "start")
        if not (upper > lower).all():
            bad = self.command_names[int(np.argmin(upper - lower))]
            raise ValueError(f"plant: command {bad!r} has command_upper <= command_lower")
        if ((start < lower - 1e-9) | (start > upper + 1e-9)).any():
            bad = self.command_names[int(np.argmax((start < lower) | (start > upper)))]
            raise ValueError(f"plant: start command {bad!r} is outside its range")
        self.batch = int(getattr(raw, "batch", 0) or 0)
        proprio0, tips0 = self._sense_raw()  # also fixes the batch size and checks the first reading
        p = proprio0.shape[1]
        self.proprio_names = _names(getattr(raw, "proprio_names", None) or [f"q{i}" for i in range(p)],
                                    "proprio_names")
        if len(self.proprio_names) != p:
            raise ValueError(f"plant: proprio_names has {len(self.proprio_names)} names, sense() gives {p} values")
        cmd_finger = _assignment(getattr(raw, "command_finger", None), n, f, "command_finger")
        prop_finger = _assignment(getattr(raw, "proprio_finger", None), p, f, "proprio_finger")
        for i in range(f):
            if not (cmd_finger == i).any() or not (prop_finger == i).any():
                raise ValueError(f"plant: tip {self.tips[i]!r} has no command or no sensed joint of its own")
        self.command_finger, self.proprio_finger = cmd_finger, prop_finger
        u, w = int(np.bincount(cmd_finger, minlength=f).max()), int(np.bincount(prop_finger, minlength=f).max())
        self._cmd_slots = self._slots(cmd_finger, f, u)  # (n,) slot of each command in the flat (F·U) layout
        self._prop_slots = self._slots(prop_finger, f, w)
        self.command_mask = self._mask(self._cmd_slots, f, u)
        self.proprio_mask = self._mask(self._prop_slots, f, w)
        self.finger_command_names = [[c for c, k in zip(self.command_names, cmd_finger, strict=True) if k == i]
                                     for i in range(f)]
        self.finger_proprio_names = [[c for c, k in zip(self.proprio_names, prop_finger, strict=True) if k == i]
                                     for i in range(f)]
        self.command_lower = self.pack_commands(self._t(lower))
        self.command_upper = self.pack_commands(self._t(upper))
        self.start = self.pack_commands(self._t(start))
        # whether every sensed joint is revolute (a plant that says so, as MujocoPlant does; a user's plant is not
        # assumed to be): the default position model's basis reads it
        self.proprio_revolute = getattr(raw, "proprio_revolute", False) is True
        plo, phi = getattr(raw, "proprio_lower", None), getattr(raw, "proprio_upper", None)
        if plo is not None and phi is not None:
            self.set_proprio_range(_vector(plo, p, "proprio_lower"), _vector(phi, p, "proprio_upper"))
        else:
            self.proprio_lower = self.proprio_upper = None

    # ---------------------------------------------------------------------------------------------- layout
    @staticmethod
    def _slots(finger: np.ndarray, n_fingers: int, width: int) -> torch.Tensor:
        slots, seen = [], [0] * n_fingers
        for k in finger:
            slots.append(int(k) * width + seen[k])
            seen[k] += 1
        return torch.tensor(slots, dtype=torch.long)

    def _mask(self, slots: torch.Tensor, n_fingers: int, width: int) -> torch.Tensor:
        mask = torch.zeros(n_fingers * width, dtype=torch.bool)
        mask[slots] = True
        return mask.reshape(n_fingers, width).to(self.device)

    def _t(self, arr) -> torch.Tensor:
        return torch.as_tensor(np.asarray(arr, dtype=np.float64)).to(dtype=self.dtype, device=self.device)

    @property
    def n_fingers(self) -> int:
        return len(self.tips)

    @property
    def chain_shape(self) -> tuple[int, ...]:
        return (self.n_fingers,)

    @property
    def n_commands(self) -> int:
        return len(self.command_names)

    def pack_commands(self, flat: torch.Tensor) -> torch.Tensor:
        """Flat (..., n) commands in :attr:`command_names` order → padded (..., F, U) (padding 0)."""
        return self._pack(flat, self._cmd_slots, self.command_mask.shape)

    def unpack_commands(self, padded: torch.Tensor) -> torch.Tensor:
        """Padded (..., F, U) → flat (..., n)."""
        return padded.reshape(*padded.shape[:-2], -1)[..., self._cmd_slots.to(padded.device)]

    def pack_proprio(self, flat: torch.Tensor) -> torch.Tensor:
        """Flat (..., P) sensed joints → padded (..., F, W)."""
        return self._pack(flat, self._prop_slots, self.proprio_mask.shape)

    def unpack_proprio(self, padded: torch.Tensor) -> torch.Tensor:
        return padded.reshape(*padded.shape[:-2], -1)[..., self._prop_slots.to(padded.device)]

    def pack_jacobian(self, flat: torch.Tensor) -> torch.Tensor:
        """(..., F, 3, P) tip Jacobians w.r.t. every sensed joint → (..., F, 3, W), each finger's own joints."""
        f, w = self.proprio_mask.shape
        out = flat.new_zeros(*flat.shape[:-1], f * w)
        out[..., self._prop_slots.to(flat.device)] = flat
        out = out.reshape(*flat.shape[:-1], f, w)  # (..., F, 3, F', W): finger f' 's slots
        return torch.stack([out[..., i, :, i, :] for i in range(f)], dim=-3)

    def command_map(self) -> torch.Tensor:
        """(F, U, W) the transmission d(command)/d(sensed joint) per finger (the raw plant's ``command_map``)."""
        raw = getattr(self.raw, "command_map", None)
        if raw is None:
            raise ValueError(f"plant: {type(self.raw).__name__} gives no command_map (the actuators' transmission), "
                             "which the model-based baselines need")
        m = self._t(raw)  # (n, P)
        if m.shape != (self.n_commands, len(self.proprio_names)):
            raise ValueError(f"plant: command_map must be ({self.n_commands}, {len(self.proprio_names)}), "
                             f"got {tuple(m.shape)}")
        rows = self.pack_commands(m.T).permute(1, 2, 0)  # (F, U, P)
        return self.pack_jacobian(rows)  # (F, U, W)

    @staticmethod
    def _pack(flat: torch.Tensor, slots: torch.Tensor, shape) -> torch.Tensor:
        out = flat.new_zeros(*flat.shape[:-1], shape[0] * shape[1])
        out[..., slots.to(flat.device)] = flat
        return out.reshape(*flat.shape[:-1], *shape)

    def set_proprio_range(self, lower, upper) -> None:
        """Set the (P,) ranges of the sensed joints (rad); they place the network's Gaussian centres."""
        lower, upper = self._t(lower), self._t(upper)
        if lower.shape != (len(self.proprio_names),) or not bool((upper > lower).all()):
            raise ValueError("proprio range: expected (P,) lower < upper")
        self.proprio_lower, self.proprio_upper = self.pack_proprio(lower), self.pack_proprio(upper)

    # ---------------------------------------------------------------------------------------------- I/O
    def _sense_raw(self) -> tuple[np.ndarray, np.ndarray]:
        out = self.raw.sense()
        if not (isinstance(out, (tuple, list)) and len(out) == 2):
            raise ValueError(f"plant: sense() must return (proprioception (B, P), tips (B, F, 3)), got "
                             f"{type(out).__name__}")
        try:
            proprio = np.asarray(out[0], dtype=np.float64)
            tips = np.asarray(out[1], dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"plant: sense() returned something that is not numbers ({exc})") from exc
        if proprio.ndim == 1:
            proprio = proprio[None]
        if tips.ndim == 2:
            tips = tips[None]
        f = len(self.tips)
        if proprio.ndim != 2 or tips.shape != (proprio.shape[0], f, 3) or (self.batch and proprio.shape[0] !=
                                                                            self.batch):
            want = self.batch or "B"
            raise ValueError(f"plant: sense() must return shapes ({want}, P) and ({want}, {f}, 3), got "
                             f"{proprio.shape} and {tips.shape}")
        if not (np.isfinite(proprio).all() and np.isfinite(tips).all()):
            raise ValueError("plant: sense() returned NaN or inf")
        if not self.batch:
            self.batch = proprio.shape[0]
        return proprio, tips

    def sense(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(θ (B, F, W) padded sensed joints, rad; x (B, F, 3) tips, metres)."""
        proprio, tips = self._sense_raw()
        return self.pack_proprio(self._t(proprio)), self._t(tips)

    def _commands_out(self, commands: torch.Tensor) -> np.ndarray:
        flat = self.unpack_commands(commands.detach())
        if flat.ndim == 1:
            flat = flat.expand(self.batch, -1)
        return flat.to(dtype=torch.float64, device="cpu").numpy()

    def apply(self, commands: torch.Tensor, seconds: float) -> None:
        """Hold (B, F, U) padded commands for ``seconds``."""
        self.raw.apply(self._commands_out(commands), float(seconds))

    def reset(self, commands: torch.Tensor | None = None) -> None:
        """Bring every instance to rest at (B, F, U) or (F, U) commands (default: the start)."""
        self.raw.reset(self._commands_out(self.start if commands is None else commands))

    def clamp(self, commands: torch.Tensor) -> torch.Tensor:
        """Clamp padded commands to their ranges."""
        return torch.maximum(torch.minimum(commands, self.command_upper), self.command_lower)

    def can_capture(self) -> bool:
        return hasattr(self.raw, "get_state") and hasattr(self.raw, "set_state")

    def get_state(self) -> np.ndarray:
        """(B, S) the state of every instance (:meth:`set_state` restores it exactly)."""
        if not self.can_capture():
            raise ValueError(f"plant: {type(self.raw).__name__} has no get_state/set_state; it cannot be restored "
                             "to a captured state")
        return np.array(self.raw.get_state(), dtype=np.float64, copy=True)

    def set_state(self, state: np.ndarray) -> None:
        if not self.can_capture():
            raise ValueError(f"plant: {type(self.raw).__name__} has no get_state/set_state")
        self.raw.set_state(np.asarray(state, dtype=np.float64))

    def with_batch(self, batch: int) -> Plant:
        """The same plant with ``batch`` instances (a new raw plant, the same model)."""
        check_int("batch", batch)
        if batch == self.batch:
            return self
        if self._rebuild is not None:
            raw = self._rebuild(batch)
        elif hasattr(self.raw, "with_batch"):
            raw = self.raw.with_batch(batch)
        else:
            raise ValueError(f"plant: {type(self.raw).__name__} cannot change its batch size")
        other = Plant(raw, self.kind, rebuild=self._rebuild, dtype=self.dtype, device=self.device)
        other.memo = self.memo
        if self.proprio_lower is not None:
            other.proprio_lower, other.proprio_upper = self.proprio_lower, self.proprio_upper
        return other

    @torch.no_grad()
    def survey_proprio(self, *, cycles: int = 4, hold_s: float = 0.2, generator: torch.Generator | None = None,
                       margin: float = 0.05) -> None:
        """Ranges of the sensed joints from what the plant senses at random commands (for a plant that gives none).

        Each instance is driven to ``cycles`` commands drawn uniformly in the command box (and to its corners'
        extremes on the first two), and the sensed joint ranges, widened by ``margin`` of each span, become
        :attr:`proprio_lower`/:attr:`proprio_upper`. Uses only commands and sensing.
        """
        lo, hi = self.command_lower, self.command_upper
        seen = [self.unpack_proprio(self.sense()[0])]
        for k in range(cycles):
            if k == 0:
                c = lo.expand(self.batch, *lo.shape)
            elif k == 1:
                c = hi.expand(self.batch, *hi.shape)
            else:
                u = torch.rand(self.batch, *lo.shape, generator=generator, dtype=lo.dtype)
                c = lo + u.to(lo.device) * (hi - lo)
            self.apply(c, hold_s)
            seen.append(self.unpack_proprio(self.sense()[0]))
        allp = torch.cat(seen)  # (N, P)
        a, b = allp.amin(0), allp.amax(0)
        span = (b - a).clamp_min(1e-3)
        self.set_proprio_range(a - margin * span, b + margin * span)


class KinematicPlant:
    """The URDF hand as a plant: commands are joint angles, ``apply`` moves there instantly, ``sense`` is (q, FK(q)).

    Args:
        hand: a :class:`~cortex_ik.hand.Hand`.
        batch: B instances.
        start: (F, W) padded start posture, rad (default :func:`cortex_ik.protocol.default_start`).

    The model behind it (:attr:`hand`) is there for the URDF baselines and metrics only.
    """

    def __init__(self, hand, batch: int = 1, *, start: torch.Tensor | None = None):
        from cortex_ik import protocol

        check_int("batch", batch)
        self.hand, self.batch = hand, batch
        q0 = protocol.default_start(hand) if start is None else start
        self.command_names = list(hand.joint_names)
        self.proprio_names = list(hand.joint_names)
        self.command_finger = self.proprio_finger = hand.finger_of_joint.cpu().numpy()
        self.command_lower = self.proprio_lower = hand.pack(hand.lower).double().cpu().numpy()
        self.command_upper = self.proprio_upper = hand.pack(hand.upper).double().cpu().numpy()
        self.start = hand.pack(q0).double().cpu().numpy()
        self.command_map = np.eye(len(self.command_names))  # commands are the joint angles: M = I
        self.tips = list(hand.tips)
        self._q0 = q0
        self.q = q0.expand(batch, *q0.shape).clone()

    def with_batch(self, batch: int) -> KinematicPlant:
        return KinematicPlant(self.hand, batch, start=self._q0)

    def _set(self, commands) -> None:
        flat = torch.as_tensor(np.asarray(commands, dtype=np.float64)).to(self.hand.lower)
        self.q = self.hand.clamp(self.hand.unpack(flat.expand(self.batch, -1)))

    def reset(self, commands) -> None:
        self._set(commands)

    def apply(self, commands, seconds: float) -> None:
        self._set(commands)

    def sense(self) -> tuple[np.ndarray, np.ndarray]:
        return self.hand.pack(self.q).double().cpu().numpy(), self.hand.fk(self.q).double().cpu().numpy()

    def get_state(self) -> np.ndarray:
        return self.hand.pack(self.q).double().cpu().numpy()

    def set_state(self, state) -> None:
        self._set(state)


def load_user_plant(path: str | Path, batch: int):
    """The object ``make_plant(batch)`` of a user's plant file.

    Raises:
        ValueError: no such file, a file that fails to import (its first error line), or one without
            ``make_plant``.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"--plant: no such file {str(path)!r}")
    name = f"_cortex_ik_user_plant_{hashlib.sha1(str(path.resolve()).encode()).hexdigest()[:10]}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ValueError(f"--plant: {str(path)!r} is not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:  # a user's file may raise anything
        sys.modules.pop(name, None)
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
        raise ValueError(f"--plant: {str(path)!r} failed to import ({type(exc).__name__}: {first})") from exc
    make = getattr(module, "make_plant", None)
    if not callable(make):
        raise ValueError(f"--plant: {str(path)!r} defines no make_plant(batch) function")
    try:
        raw = make(batch)
    except Exception as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
        raise ValueError(f"--plant: make_plant({batch}) in {str(path)!r} failed ({type(exc).__name__}: "
                         f"{first})") from exc
    return raw


def make_plant(kind: str, path: str | Path, batch: int, *, tips=None, base: str | None = None,
               start: dict[str, float] | None = None, dtype=torch.float64, device=None) -> Plant:
    """A :class:`Plant` of ``kind`` ``"mujoco"`` (an MJCF) or ``"user"`` (a plant file) with ``batch`` instances.

    Raises:
        ValueError: a bad file or plant (see :class:`Plant`, :func:`load_user_plant` and the MuJoCo plant).
    """
    check_int("batch", batch)
    if kind == "mujoco":
        from cortex_ik.mujoco_plant import MujocoPlant

        raw = MujocoPlant(path, batch, tips=tips, base=base, start=start)
        return Plant(raw, "mujoco", dtype=dtype, device=device)
    if kind == "user":
        if start:
            raise ValueError("--start: a user plant starts at its own `start` commands; it takes no --start")
        raw = load_user_plant(path, batch)
        return Plant(raw, "user", rebuild=lambda b: load_user_plant(path, b), dtype=dtype, device=device)
    raise ValueError(f"plant: kind must be 'mujoco' or 'user' here, got {kind!r}")


def plant_record(plant: Plant, path: str | Path) -> dict:
    """What a checkpoint keeps of a command plant: enough to re-create it and to notice a changed file."""
    return {
        "kind": plant.kind, "path": str(Path(path).resolve()), "sha256": file_sha256(path),
        "tips": list(plant.tips), "base": getattr(plant.raw, "base", None),
        "command_names": list(plant.command_names), "proprio_names": list(plant.proprio_names),
        "start": plant.unpack_commands(plant.start).double().cpu(),
        "proprio_lower": plant.unpack_proprio(plant.proprio_lower).double().cpu(),
        "proprio_upper": plant.unpack_proprio(plant.proprio_upper).double().cpu(),
    }


def check_plant_record(record: dict, plant: Plant, path: str | Path | None = None) -> None:
    """Refuse a plant that is not the one a checkpoint was trained on (its file's sha256, its names).

    Raises:
        ValueError: the file changed, or its commands, sensed joints or tips differ.
    """
    if not record:
        return
    if path is not None and record.get("sha256") and file_sha256(path) != record["sha256"]:
        raise ValueError(f"plant: {str(path)!r} (sha256 {file_sha256(path)[:12]}…) is not the model file this "
                         f"checkpoint was trained on (sha256 {str(record['sha256'])[:12]}…)")
    for key in ("command_names", "proprio_names", "tips"):
        if key in record and list(record[key]) != list(getattr(plant, key)):
            raise ValueError(f"plant: trained for {key} {list(record[key])}, the plant has {list(getattr(plant, key))}")
