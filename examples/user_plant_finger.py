"""A *user plant*: a servo-driven 4-joint finger, in pure numpy, standing for someone's own robot or simulator.

Use it with ``python train/babble.py --plant examples/user_plant_finger.py`` (then ``eval/reach.py`` re-creates it
from the checkpoint). The library learns it from the commands it sends and what ``sense()`` returns alone; nothing
below is read by the library except the plant protocol (DESIGN.md, "Plants"):

    make_plant(batch) → plant with
        command_names (3 str), command_lower, command_upper, start (3 float64 each), tips (["tip"]),
        reset(commands)            (B, 3): every instance brought to rest at those commands,
        apply(commands, seconds)   (B, 3): commands held for that long,
        sense()                    → proprioception (B, 4) rad, tips (B, 1, 3) metres,
    and the optional proprio_names (4 str), command_finger (3 ints), proprio_finger (4 ints),
    get_state() → (B, 3) float64 and set_state(state).

What it models (a human-like index finger; the learner knows none of these numbers):

* Kinematics. Abduction at the knuckle (about the palm's dorsal axis y), then three flexion joints MCP, PIP,
  DIP in the finger's plane, links 47, 28 and 22 mm; the knuckle sits at (10, 4, 88) mm in the palm frame
  (x radial, y dorsal, z distal along the palm). Flexion curls the tip palmar (−y); abduction swings it to +x.
* Encoder offsets. Every encoder zero differs from the kinematic zero (−2°, +4°, −3°, +2° for abduction, MCP,
  PIP, DIP): proprioception and commands are encoder readings, the geometry runs on the true angles.
* Passive coupling. The DIP has no actuator: a linkage makes it follow the PIP, DIP = 0.7·PIP + 0.04·sin(2·PIP)
  (true angles, like the human DIP). It is sensed (proprioception has 4 angles for 3 commands).
* Servo lag. Each commanded joint follows its command (the servo closes its loop on its own encoder) with
  first-order dynamics, time constant 40 ms, at most 4 rad/s, integrated at 1 ms substeps by the exact
  exponential update (a last, shorter substep when ``seconds`` is not a whole number of milliseconds).
  Commands outside [command_lower, command_upper] are saturated there by the servo.

All arrays are float64; commands and proprioception in radians (encoder readings), tips in metres.
"""

from __future__ import annotations

import math

import numpy as np

# ---- the plant's hidden parameters (the library never reads these) ----
LINKS_M = (0.047, 0.028, 0.022)  # MCP→PIP, PIP→DIP, DIP→tip
KNUCKLE_M = (0.010, 0.004, 0.088)  # the abduction/MCP centre in the palm frame
JOINT_OFFSETS_RAD = tuple(math.radians(d) for d in (-2.0, 4.0, -3.0, 2.0))  # encoder − kinematic angle
COUPLING_RATIO = 0.7  # DIP ≈ 0.7·PIP
COUPLING_WIGGLE = 0.04  # + 0.04·sin(2·PIP)
TAU_S = 0.040  # servo time constant
RATE_LIMIT_RAD_S = 4.0  # servo speed limit
SUBSTEP_S = 0.001  # internal integration step

COMMAND_NAMES = ("abduction", "mcp", "pip")
PROPRIO_NAMES = ("abduction", "mcp", "pip", "dip")
COMMAND_LOWER = (-0.30, -0.15, 0.05)  # encoder units, rad
COMMAND_UPPER = (0.30, 1.45, 1.65)


def dip_from_pip(pip: np.ndarray) -> np.ndarray:
    """The passive linkage: the DIP's true angle from the PIP's true angle (rad)."""
    pip = np.asarray(pip, dtype=np.float64)
    return COUPLING_RATIO * pip + COUPLING_WIGGLE * np.sin(2.0 * pip)


def fingertip(q_true: np.ndarray) -> np.ndarray:
    """Tip position (..., 3) in metres, palm frame, from the four TRUE joint angles (..., 4)."""
    abd, mcp, pip, dip = np.moveaxis(np.asarray(q_true, dtype=np.float64), -1, 0)
    phi1, phi2 = mcp, mcp + pip
    phi3 = phi2 + dip
    l1, l2, l3 = LINKS_M
    along = l1 * np.cos(phi1) + l2 * np.cos(phi2) + l3 * np.cos(phi3)  # in the finger's plane, distal
    palmar = l1 * np.sin(phi1) + l2 * np.sin(phi2) + l3 * np.sin(phi3)  # in the finger's plane, toward −y
    kx, ky, kz = KNUCKLE_M
    return np.stack([kx + np.sin(abd) * along, ky - palmar, kz + np.cos(abd) * along], axis=-1)


class FingerPlant:
    """``batch`` independent instances of the finger. State: the three actuated TRUE joint angles (B, 3)."""

    def __init__(self, batch: int):
        if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or batch < 1:
            raise ValueError(f"batch: expected a positive int, got {batch!r}")
        self.batch = int(batch)
        self._offsets = np.asarray(JOINT_OFFSETS_RAD, dtype=np.float64)
        self._lower = np.asarray(COMMAND_LOWER, dtype=np.float64)
        self._upper = np.asarray(COMMAND_UPPER, dtype=np.float64)
        self._q = np.empty((self.batch, 3), dtype=np.float64)  # actuated true angles: abduction, MCP, PIP
        self.reset(np.broadcast_to(self.start, (self.batch, 3)))

    # ---- protocol: description ----
    @property
    def command_names(self) -> list[str]:
        return list(COMMAND_NAMES)

    @property
    def command_lower(self) -> np.ndarray:
        return self._lower.copy()

    @property
    def command_upper(self) -> np.ndarray:
        return self._upper.copy()

    @property
    def start(self) -> np.ndarray:
        return 0.5 * (self._lower + self._upper)

    @property
    def tips(self) -> list[str]:
        return ["tip"]

    @property
    def proprio_names(self) -> list[str]:
        return list(PROPRIO_NAMES)

    @property
    def command_finger(self) -> list[int]:
        return [0, 0, 0]

    @property
    def proprio_finger(self) -> list[int]:
        return [0, 0, 0, 0]

    # ---- protocol: driving and sensing ----
    def reset(self, commands) -> None:
        """Bring every instance to rest at ``commands`` (B, 3): joints there, the servos settled."""
        self._q = self._servo_target(self._commands(commands, "commands"))

    def apply(self, commands, seconds) -> None:
        """Hold ``commands`` (B, 3) for ``seconds`` (≥ 0) of servo dynamics."""
        target = self._servo_target(self._commands(commands, "commands"))
        seconds = _seconds(seconds)
        whole = int(math.floor(seconds / SUBSTEP_S + 1e-9))
        for _ in range(whole):
            self._step(target, SUBSTEP_S)
        rest = seconds - whole * SUBSTEP_S
        if rest > 1e-12:
            self._step(target, rest)

    def sense(self) -> tuple[np.ndarray, np.ndarray]:
        """(proprioception (B, 4): encoder readings of abduction, MCP, PIP, DIP in rad; tips (B, 1, 3) metres)."""
        q_true = self._full(self._q)
        return q_true + self._offsets, fingertip(q_true)[:, None, :]

    # ---- optional: state capture ----
    def get_state(self) -> np.ndarray:
        """(B, 3) float64: the actuated true joint angles (the whole dynamic state; the DIP follows the PIP)."""
        return self._q.copy()

    def set_state(self, state) -> None:
        self._q = _array(state, "state", (self.batch, 3)).copy()

    # ---- internals ----
    def _commands(self, commands, name: str) -> np.ndarray:
        return _array(commands, name, (self.batch, 3))

    def _servo_target(self, commands: np.ndarray) -> np.ndarray:
        """The true angles each servo drives to: the saturated command, minus its encoder offset."""
        return np.clip(commands, self._lower, self._upper) - self._offsets[:3]

    def _step(self, target: np.ndarray, dt: float) -> None:
        delta = (target - self._q) * (1.0 - math.exp(-dt / TAU_S))  # exact first-order update over dt
        limit = RATE_LIMIT_RAD_S * dt
        self._q = self._q + np.clip(delta, -limit, limit)

    @staticmethod
    def _full(q: np.ndarray) -> np.ndarray:
        """(B, 4) true angles: the actuated three and the passive DIP."""
        return np.concatenate([q, dip_from_pip(q[:, 2:3])], axis=1)

    def __repr__(self) -> str:
        return f"FingerPlant(batch={self.batch})"


def _array(value, name: str, shape: tuple[int, ...]) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a float array of shape {shape}, got {type(value).__name__}") from exc
    if arr.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected finite values, got NaN or inf")
    return arr


def _seconds(seconds) -> float:
    try:
        value = float(seconds)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"seconds: expected a number, got {seconds!r}") from exc
    if not math.isfinite(value) or value < 0.0:
        raise ValueError(f"seconds: expected a finite number ≥ 0, got {seconds!r}")
    return value


def make_plant(batch: int) -> FingerPlant:
    """The protocol's entry point: ``batch`` independent fingers, each at rest at ``start``."""
    return FingerPlant(batch)


if __name__ == "__main__":  # a step response: python examples/user_plant_finger.py
    plant = make_plant(1)
    step = plant.start + np.array([0.0, 0.3, 0.0])
    print(f"{'t ms':>5} {'MCP cmd':>8} {'MCP sensed':>10}  tip mm")
    for t_ms in range(0, 201, 20):
        proprio, tips = plant.sense()
        print(f"{t_ms:5d} {step[1]:8.4f} {proprio[0, 1]:10.4f}  {np.array2string(1e3 * tips[0, 0], precision=2)}")
        plant.apply(step[None], 0.020)
