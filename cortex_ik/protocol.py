"""The centre-out protocol of Gentili et al. (2011), Fig. 2, derived from the start posture.

Start posture q0 = (FFJ4, FFJ3, FFJ2, FFJ1) = (0°, 10°, 60°, 30°) with fingertip p0. Eighteen
targets in three planes normal to x: the middle plane through p0 (8 targets 15 mm from p0 every 45°
in the y–z plane, starting at +y), and the back (x − 10 mm, adduction side) and front (x + 10 mm,
abduction side) planes with 5 targets each (the plane's point opposite p0, and 10 mm from it along
+y, +z, −y, −z). Also the singular-region targets of Fig. 4A.
"""

from __future__ import annotations

import math

import torch

from cortex_ik._validate import as_float_tensor, check_finite

__all__ = [
    "Q0_DEG",
    "PLANES",
    "start_posture",
    "default_start",
    "targets",
    "target_planes",
    "singular_targets",
]

#: Start posture, degrees, joint order FFJ4, FFJ3, FFJ2, FFJ1.
Q0_DEG = (0.0, 10.0, 60.0, 30.0)
#: Plane names in target order.
PLANES = ("middle", "back", "front")

_MIDDLE_RADIUS = 0.015  # m
_PLANE_OFFSET = 0.010  # m, back plane at −x, front plane at +x
_SIDE_STEP = 0.010  # m


def start_posture(*, dtype=torch.float64, device=None) -> torch.Tensor:
    """(4,) the start posture q0 in rad."""
    return torch.tensor(Q0_DEG, dtype=dtype, device=device).deg2rad()


def default_start(finger) -> torch.Tensor:
    """(n,) where a movement starts when none is given: q0 for a 4-joint finger, else mid-range, rad.

    In the finger's dtype and on its device.
    """
    lo = finger.lower
    if finger.n_joints == len(Q0_DEG):
        return start_posture(dtype=lo.dtype, device=lo.device)
    return 0.5 * (lo + finger.upper)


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


def singular_targets(*, dtype=torch.float64, device=None) -> torch.Tensor:
    """(3, 3) Fig. 4A targets: the outstretched fingertip and 1 and 2 mm beyond it along the finger (+z)."""
    return torch.tensor(
        [[0.033, 0.0, 0.191], [0.033, 0.0, 0.192], [0.033, 0.0, 0.193]], dtype=dtype, device=device
    )
