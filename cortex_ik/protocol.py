"""The centre-out protocol of Gentili et al. (2011), Fig. 2, derived from the start posture.

Start posture q0 = (FFJ4, FFJ3, FFJ2, FFJ1) = (0°, 10°, 60°, 30°) with fingertip p0. Eighteen
targets in three planes normal to x: the middle plane through p0 (8 targets 15 mm from p0 every 45°
in the y–z plane, starting at +y), and the back (x − 10 mm, adduction side) and front (x + 10 mm,
abduction side) planes with 5 targets each (the plane's point opposite p0, and 10 mm from it along
+y, +z, −y, −z). Also the singular-region targets of Fig. 4A.

Start postures are by joint name (:data:`START_DEG`): the paper's q0 for every Shadow finger (FF, MF, RF, LF;
LFJ5 = 0°) and a documented thumb posture; any other joint starts in the middle of its (mimic-narrowed) range
(:func:`default_start`). Evaluation targets per finger (:func:`finger_targets`): the 18-target construction around
each Shadow finger's own start fingertip; for the thumb and every other robot, the fingertip positions of 18
seeded postures within ±0.3 rad of the start posture (:func:`posture_targets`), reachable by construction.
"""

from __future__ import annotations

import math

import torch

from cortex_ik._validate import as_float_tensor, check_finite, parse_finite, suggest

__all__ = [
    "Q0_DEG",
    "PLANES",
    "START_DEG",
    "THUMB_START_DEG",
    "start_posture",
    "default_start",
    "start_from_names",
    "parse_start",
    "parse_named_start",
    "targets",
    "target_planes",
    "posture_targets",
    "finger_targets",
    "singular_targets",
]

#: Start posture, degrees, joint order FFJ4, FFJ3, FFJ2, FFJ1.
Q0_DEG = (0.0, 10.0, 60.0, 30.0)
#: Plane names in target order.
PLANES = ("middle", "back", "front")
#: The thumb's start posture, degrees, THJ5, THJ4, THJ3, THJ2, THJ1: no rotation of the base, THJ4 in the middle
#: of its 0–70° range, the distal joint bent like the fingers' DIP (30°); the thumb tip is then about 80 mm
#: from the palm on its palm side, opposite the index finger's knuckle.
THUMB_START_DEG = (0.0, 35.0, 0.0, 0.0, 30.0)
#: Start angles by joint name, degrees: the paper's q0 for FF, MF, RF and LF (LFJ5 = 0), and the thumb's.
START_DEG: dict[str, float] = {
    **{f"rh_{f}J{j}": d for f in ("FF", "MF", "RF", "LF") for j, d in zip((4, 3, 2, 1), Q0_DEG, strict=True)},
    "rh_LFJ5": 0.0,
    **{f"rh_THJ{j}": d for j, d in zip((5, 4, 3, 2, 1), THUMB_START_DEG, strict=True)},
}
#: Fingers whose evaluation targets are the paper's 18-target construction (the others': seeded postures).
PAPER_TARGET_TIPS = ("rh_fftip", "rh_mftip", "rh_rftip", "rh_lftip")
#: Joint offsets, rad, of the seeded postures whose fingertips are the evaluation targets of other fingers.
POSTURE_SPREAD_RAD = 0.3
#: Seed of those postures.
POSTURE_SEED = 2011

_MIDDLE_RADIUS = 0.015  # m
_PLANE_OFFSET = 0.010  # m, back plane at −x, front plane at +x
_SIDE_STEP = 0.010  # m


def start_posture(*, dtype=torch.float64, device=None) -> torch.Tensor:
    """(4,) the start posture q0 in rad."""
    return torch.tensor(Q0_DEG, dtype=dtype, device=device).deg2rad()


def _known_start_deg(name: str) -> float | None:
    """The start angle, degrees, of a joint named as the Shadow hand names it (``rh_FFJ3``), or None."""
    return START_DEG.get(name)


def default_start(plant) -> torch.Tensor:
    """Where a movement starts when none is given, rad, in the plant's dtype and on its device.

    Each joint by name: :data:`START_DEG` for the Shadow joints (the paper's q0), the middle of its range
    otherwise. For a :class:`~cortex_ik.kinematics.Finger` (n,); for a :class:`~cortex_ik.hand.Hand` the padded
    (F, W) posture (padding slots 0).
    """
    fingers = getattr(plant, "fingers", None)
    if fingers is None:
        return _finger_start(plant)
    out = torch.zeros_like(plant.lower)
    for i, finger in enumerate(fingers):
        out[i, : finger.n_joints] = _finger_start(finger)
    return out


def _finger_start(finger) -> torch.Tensor:
    lo, hi = finger.lower, finger.upper
    mid = 0.5 * (lo + hi)
    deg = [_known_start_deg(name) for name in finger.joint_names]
    known = torch.tensor([math.radians(d) if d is not None else 0.0 for d in deg], dtype=lo.dtype, device=lo.device)
    mask = torch.tensor([d is not None for d in deg], device=lo.device)
    return finger.clamp(torch.where(mask, known, mid))


def parse_start(text: str, joint_names: list[str], *, name: str = "--start") -> dict[str, float]:
    """``--start`` as {joint: degrees}: ``JOINT=DEG,...`` by URDF joint name, or one number per joint in order.

    Raises:
        ValueError: an unknown joint (with close names), a joint named twice, a bad number, or the wrong count.
    """
    text = str(text).strip()
    parts = [p.strip() for p in text.split(",") if p.strip()]
    if not parts:
        raise ValueError(f"{name}: expected JOINT=DEG,... or one angle per joint, got {text!r}")
    out: dict[str, float] = {}
    named = ["=" in p for p in parts]
    if any(named) and not all(named):
        raise ValueError(f"{name}: expected every entry as JOINT=DEG (or none), got {text!r}")
    if not any(named):
        if len(parts) != len(joint_names):
            raise ValueError(f"{name}: expected {len(joint_names)} comma-separated numbers (one per joint: "
                             f"{', '.join(joint_names)}) or JOINT=DEG entries, got {len(parts)} in {text!r}")
        pairs = list(zip(joint_names, parts, strict=True))
    else:
        pairs = [tuple(p.split("=", 1)) for p in parts]
    for joint, value in pairs:
        joint = joint.strip()
        if joint not in joint_names:
            raise ValueError(f"{name}: {joint!r} is not an actuated joint of this robot "
                             f"({suggest(joint, joint_names, what='joints')})")
        if joint in out:
            raise ValueError(f"{name}: joint {joint!r} given twice")
        out[joint] = parse_finite(name, value, text)
    return out


def parse_named_start(text: str, *, name: str = "--start") -> dict[str, float]:
    """``JOINT=DEG,...`` as {joint: degrees} without a joint list (a command plant checks the names itself).

    Raises:
        ValueError: an entry without ``=``, a joint named twice, a bad number, or nothing given.
    """
    out: dict[str, float] = {}
    for part in (p.strip() for p in str(text).split(",") if p.strip()):
        if "=" not in part:
            raise ValueError(f"{name}: expected JOINT=DEG entries for a physics plant, got {part!r}")
        joint, value = (s.strip() for s in part.split("=", 1))
        if joint in out:
            raise ValueError(f"{name}: joint {joint!r} given twice")
        out[joint] = parse_finite(name, value, text)
    if not out:
        raise ValueError(f"{name}: expected JOINT=DEG,..., got {text!r}")
    return out


def start_from_names(plant, start_deg: dict[str, float] | None, *, name: str = "--start",
                     base: torch.Tensor | None = None) -> torch.Tensor:
    """``base`` (default :func:`default_start`) with the named joints replaced (degrees), each checked against its
    limits.

    Returns:
        (n,) for a finger, (F, W) for a hand, rad (a new tensor).

    Raises:
        ValueError: an unknown joint, or an angle outside its joint's limits.
    """
    q = default_start(plant) if base is None else base.clone()
    if not start_deg:
        return q
    fingers = getattr(plant, "fingers", None) or [plant]
    names = [n for f in fingers for n in f.joint_names]
    for joint in start_deg:
        if joint not in names:
            raise ValueError(f"{name}: {joint!r} is not an actuated joint of this robot "
                             f"({suggest(joint, names, what='joints')})")
    tol = 1e-9
    for i, finger in enumerate(fingers):
        for j, joint in enumerate(finger.joint_names):
            if joint not in start_deg:
                continue
            deg = float(start_deg[joint])
            lo, hi = float(finger.lower[j]), float(finger.upper[j])
            if not (math.isfinite(deg) and lo - tol <= math.radians(deg) <= hi + tol):
                raise ValueError(f"{name}: {joint} = {deg:g}° is outside its limits "
                                 f"[{math.degrees(lo):g}°, {math.degrees(hi):g}°]")
            value = min(max(math.radians(deg), lo), hi)
            if getattr(plant, "fingers", None) is None:
                q[j] = value
            else:
                q[i, j] = value
    return q


def targets(p0: torch.Tensor) -> torch.Tensor:
    """The 18 centre-out targets around the start fingertip.

    Args:
        p0: (3,) start fingertip position, metres (the finger's ``fk(start_posture())``).

    Returns:
        (18, 3) targets in metres: 1–8 middle, 9–13 back, 14–18 front (DESIGN.md's table).

    Raises:
        ValueError: ``p0`` is not 3 finite numbers.
    """
    p0 = as_float_tensor("p0", p0)
    if p0.numel() != 3:
        raise ValueError(f"p0: expected shape (3,) (start fingertip, metres), got {tuple(p0.shape)}")
    check_finite("p0", p0)
    p0 = p0.reshape(3)
    rows = []
    for k in range(8):  # every 45° in the y–z plane, from +y toward +z
        a = k * math.pi / 4
        rows.append(p0 + p0.new_tensor([0.0, _MIDDLE_RADIUS * math.cos(a), _MIDDLE_RADIUS * math.sin(a)]))
    s = _SIDE_STEP
    offsets = [(0.0, 0.0), (s, 0.0), (0.0, s), (-s, 0.0), (0.0, -s)]  # centre, +y, +z, −y, −z
    for dx in (-_PLANE_OFFSET, _PLANE_OFFSET):  # back, front
        for dy, dz in offsets:
            rows.append(p0 + p0.new_tensor([dx, dy, dz]))
    return torch.stack(rows)


def target_planes() -> list[str]:
    """Plane label of each of the 18 targets, in order."""
    return ["middle"] * 8 + ["back"] * 5 + ["front"] * 5


def posture_targets(finger, q0: torch.Tensor, n: int = 18, *, seed: int = POSTURE_SEED,
                    spread_rad: float = POSTURE_SPREAD_RAD) -> torch.Tensor:
    """(n, 3) reachable targets: fingertips of ``n`` seeded postures q0 + U(±spread), clamped to the limits.

    Args:
        finger: a :class:`~cortex_ik.kinematics.Finger`. q0: (n_joints,) its start posture, rad.
    """
    gen = torch.Generator().manual_seed(seed)
    u = torch.rand(n, finger.n_joints, generator=gen, dtype=torch.float64).to(q0)
    return finger.fk(finger.clamp(q0 + (2.0 * u - 1.0) * spread_rad))


def finger_targets(finger, q0: torch.Tensor) -> tuple[torch.Tensor, list[str]]:
    """A finger's 18 evaluation targets and their plane labels (see the module docstring).

    Returns:
        (18, 3) metres and 18 labels: the paper's planes for :data:`PAPER_TARGET_TIPS` whose joints start at the
        paper's q0, otherwise ``"posture"`` for each seeded posture target.
    """
    paper = finger.tip in PAPER_TARGET_TIPS and all(_known_start_deg(j) is not None for j in finger.joint_names)
    if paper:
        return targets(finger.fk(q0)), target_planes()
    return posture_targets(finger, q0), ["posture"] * 18


def singular_targets(*, dtype=torch.float64, device=None) -> torch.Tensor:
    """(3, 3) Fig. 4A targets: the outstretched fingertip and 1 and 2 mm beyond it along the finger (+z)."""
    return torch.tensor(
        [[0.033, 0.0, 0.191], [0.033, 0.0, 0.192], [0.033, 0.0, 0.193]], dtype=dtype, device=device
    )
