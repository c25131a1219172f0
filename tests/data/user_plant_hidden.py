"""A *hidden* user plant for the generalisation benchmark: the finger of ``examples/user_plant_finger.py`` with
other numbers and a gravity-like load. The library has never been tuned on it.

Load it like any user plant (``train/babble.py --plant tests/data/user_plant_hidden.py``); the protocol is the
one of DESIGN.md, "Plants" (make_plant(batch); command_names, command_lower, command_upper, start, tips,
reset, apply, sense; optional proprio_names, command_finger, proprio_finger, get_state, set_state).

What it models (none of it known to the learner):

* Kinematics. Abduction at the knuckle (about the palm's dorsal axis y), then flexion joints MCP, PIP, DIP,
  links 52, 31 and 19 mm; the knuckle at (−8, 6, 94) mm in the palm frame (x radial, y dorsal, z distal).
* Encoder offsets (encoder − kinematic angle): +3°, −5°, +6°, −4° for abduction, MCP, PIP, DIP.
* Passive coupling: DIP = 0.62·PIP + 0.05·(1 − cos PIP) (true angles).
* Servo lag: first order, time constant 55 ms, at most 5 rad/s, exact exponential update at 1 ms substeps.
* Gravity-like load (gravity along −y, the palm horizontal, facing down): the MCP servo settles off its
  command by a steady-state error 0.004 rad · cos(elevation), elevation being the angle of the knuckle→tip line
  above the palm plane (it flexes further while the finger points out, less when it curls back): at most
  0.004 rad × 102 mm ≈ 0.41 mm at the tip. The MCP's sensed angle shows that error; the command does not.

All arrays are float64; commands and proprioception in radians (encoder readings), tips in metres.
"""

from __future__ import annotations

import math

import numpy as np

# ---- the plant's hidden parameters (the library never reads these) ----
LINKS_M = (0.052, 0.031, 0.019)  # MCP→PIP, PIP→DIP, DIP→tip
KNUCKLE_M = (-0.008, 0.006, 0.094)  # the abduction/MCP centre in the palm frame
JOINT_OFFSETS_RAD = tuple(math.radians(d) for d in (3.0, -5.0, 6.0, -4.0))  # encoder − kinematic angle
COUPLING_RATIO = 0.62  # DIP ≈ 0.62·PIP
COUPLING_WIGGLE = 0.05  # + 0.05·(1 − cos PIP)
TAU_S = 0.055  # servo time constant
RATE_LIMIT_RAD_S = 5.0  # servo speed limit
SUBSTEP_S = 0.001  # internal integration step
DROOP_RAD = 0.004  # the MCP's steady-state error under load, × cos(elevation)

COMMAND_NAMES = ("abduction", "mcp", "pip")
PROPRIO_NAMES = ("abduction", "mcp", "pip", "dip")
COMMAND_LOWER = (-0.35, -0.10, 0.00)  # encoder units, rad
COMMAND_UPPER = (0.25, 1.50, 1.60)


def dip_from_pip(pip: np.ndarray) -> np.ndarray:
    """The passive linkage: the DIP's true angle from the PIP's true angle (rad)."""
    pip = np.asarray(pip, dtype=np.float64)
    return COUPLING_RATIO * pip + COUPLING_WIGGLE * (1.0 - np.cos(pip))


def cos_elevation(q_true: np.ndarray) -> np.ndarray:
    """cos of the knuckle→tip line's elevation above the palm plane (signed: < 0 once the tip curls behind)."""
    _, mcp, pip, dip = np.moveaxis(np.asarray(q_true, dtype=np.float64), -1, 0)
    phi2 = mcp + pip
    phi3 = phi2 + dip
    l1, l2, l3 = LINKS_M
    along = l1 * np.cos(mcp) + l2 * np.cos(phi2) + l3 * np.cos(phi3)
    palmar = l1 * np.sin(mcp) + l2 * np.sin(phi2) + l3 * np.sin(phi3)
    return along / np.hypot(along, palmar)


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
    """``batch`` independent instances of the finger. State: the three actuated TRUE joint angles (B, 3).

    ``droop_rad`` scales the gravity-like load (0 switches it off; the benchmark uses the default).
    """

    def __init__(self, batch: int, *, droop_rad: float = DROOP_RAD):
        if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or batch < 1:
            raise ValueError(f"batch: expected a positive int, got {batch!r}")
        self.batch = int(batch)
        self._droop = float(droop_rad)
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
        """Bring every instance to rest at ``commands`` (B, 3): joints there, the servos settled under the load."""
        target = self._servo_target(self._commands(commands, "commands"))
        q = target
        for _ in range(50):  # the rest posture is a fixed point of a contraction (factor ≤ DROOP_RAD)
            q_next = target + self._load(q)
            done = np.array_equal(q_next, q)
            q = q_next
            if done:
                break
        self._q = q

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

    def _load(self, q: np.ndarray) -> np.ndarray:
        """(B, 3) the servos' steady-state error under the load at actuated true angles ``q``: the MCP's only."""
        load = np.zeros_like(q)
        load[:, 1] = self._droop * cos_elevation(self._full(q))
        return load

    def _step(self, target: np.ndarray, dt: float) -> None:
        # exact first-order update over dt toward the loaded target (the load taken at the substep's start)
        delta = (target + self._load(self._q) - self._q) * (1.0 - math.exp(-dt / TAU_S))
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


if __name__ == "__main__":  # a step response: python tests/data/user_plant_hidden.py
    plant = make_plant(1)
    step = plant.start + np.array([0.0, 0.3, 0.0])
    print(f"{'t ms':>5} {'MCP cmd':>8} {'MCP sensed':>10}  tip mm")
    for t_ms in range(0, 201, 20):
        proprio, tips = plant.sense()
        print(f"{t_ms:5d} {step[1]:8.4f} {proprio[0, 1]:10.4f}  {np.array2string(1e3 * tips[0, 0], precision=2)}")
        plant.apply(step[None], 0.020)
