"""Continuous movements: the fingertip follows a path in time, with the path fed forward.

A reach's GO-gated feedback, dθ = g(t) G (x_T − x) dt, lags a moving target by about its speed over g0 (0.6 mm on
a 10 mm circle at 0.5 Hz). Tracking instead feeds the path forward: every control step aims at where the path
will be at the end of the step,

    θ ← clamp(θ + G(θ) (x_d(t + dt) − x(θ)))                         (one DIRECT step toward the next sample)

repeated ``iterations`` times per step (vision sampled that many times faster than the 5 ms control step), so the
error left at each sample is about (I − J G)^iterations times the path's displacement over one step. Joint limits
are handled as in reaching (:class:`cortex_ik.limits.LimitAware`).

Built-in paths (:func:`shape_path`): a circle, a figure eight and a triangle through the start fingertip, in a
plane of the base frame (the y–z plane for the Shadow fingers: their flexion plane).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from cortex_ik._validate import as_float_tensor, check_finite, check_positive
from cortex_ik.limits import LimitAware

__all__ = ["TrackResult", "track", "shape_path", "SHAPES", "interpolate"]

#: Built-in path shapes.
SHAPES = ("circle", "eight", "triangle")


@dataclass
class TrackResult:
    """A tracked path at the control steps.

    Attributes:
        t: (T,) times, s. q: (T, *C, n) joint angles, rad. x: (T, *C, 3) fingertips, metres.
        target: (T, *C, 3) the path at those times, metres. error_mm: (T, *C) fingertip–path distance, mm.
    """

    t: torch.Tensor
    q: torch.Tensor
    x: torch.Tensor
    target: torch.Tensor
    error_mm: torch.Tensor

    def rms_mm(self, after_s: float = 0.5) -> torch.Tensor:
        """(*C,) RMS of the error over the samples after ``after_s`` seconds, mm."""
        keep = self.t > after_s - 1e-12
        return self.error_mm[keep].pow(2).mean(0).sqrt()


def interpolate(times: torch.Tensor, values: torch.Tensor, at: torch.Tensor) -> torch.Tensor:
    """Piecewise-linear values (T, ...) at times ``at`` (M,), held constant outside [times[0], times[-1]]."""
    times, at = times.contiguous(), at.clamp(times[0], times[-1]).contiguous()
    idx = torch.searchsorted(times, at, right=True).clamp(1, len(times) - 1)
    t0, t1 = times[idx - 1], times[idx]
    w = ((at - t0) / (t1 - t0).clamp_min(torch.finfo(times.dtype).tiny)).reshape(-1, *([1] * (values.ndim - 1)))
    return values[idx - 1] * (1 - w) + values[idx] * w


def check_path(times, points) -> tuple[torch.Tensor, torch.Tensor]:
    """Validate a path: times (T,) strictly increasing from ≥ 0, points (T, ..., 3) finite.

    Raises:
        ValueError: fewer than 2 samples, non-increasing or non-finite times, or bad points.
    """
    times = as_float_tensor("t", times).reshape(-1)
    points = as_float_tensor("path", points)
    if times.numel() < 2:
        raise ValueError(f"t: expected at least 2 path samples, got {times.numel()}")
    check_finite("t", times)
    if not bool((times[1:] > times[:-1]).all()):
        k = int((times[1:] <= times[:-1]).nonzero()[0]) + 1
        raise ValueError(f"t: expected strictly increasing times, got t = {float(times[k]):g} after "
                         f"{float(times[k - 1]):g} at sample {k + 1}")
    if float(times[0]) < 0:
        raise ValueError(f"t: expected times from 0 on, got {float(times[0]):g}")
    if points.shape[0] != times.numel() or points.shape[-1] != 3:
        raise ValueError(f"path: expected ({times.numel()}, ..., 3) points, got {tuple(points.shape)}")
    check_finite("path", points)
    return times, points


def shape_path(shape: str, start: torch.Tensor, *, size_m: float = 0.010, frequency_hz: float = 0.5,
               duration_s: float | None = None, dt: float = 0.005, plane: tuple[int, int] = (1, 2)):
    """A built-in path through ``start`` (3,): samples every ``dt`` over ``duration_s`` (default 2 periods).

    Args:
        shape: ``"circle"`` (diameter ``size_m``), ``"eight"`` (a lemniscate ``size_m`` wide) or ``"triangle"``
            (an equilateral triangle of side ``size_m``, traced at constant speed).
        start: (3,) the start fingertip, metres; the path begins there.
        frequency_hz: laps per second.
        plane: the two base-frame axes of the path's plane (default y–z).

    Returns:
        ``(t, points)``: (T,) seconds and (T, 3) metres.

    Raises:
        ValueError: an unknown shape or a non-positive size, frequency or duration.
    """
    if shape not in SHAPES:
        raise ValueError(f"shape: expected one of {', '.join(SHAPES)}, got {shape!r}")
    check_positive("size", size_m)
    check_positive("frequency", frequency_hz)
    duration_s = 2.0 / frequency_hz if duration_s is None else duration_s
    check_positive("duration", duration_s)
    start = torch.as_tensor(start, dtype=torch.float64).reshape(3)
    t = torch.arange(0.0, duration_s + dt / 2, dt, dtype=torch.float64)
    phase = 2 * math.pi * frequency_hz * t
    a, b = plane
    offset = torch.zeros(t.numel(), 3, dtype=torch.float64)
    if shape == "circle":  # through the start point, centred half a diameter along +axis a
        r = size_m / 2
        offset[:, a] = r * (1 - torch.cos(phase))
        offset[:, b] = r * torch.sin(phase)
    elif shape == "eight":  # a lemniscate of Gerono crossing itself at the start point
        w = size_m / 2
        offset[:, a] = w * torch.sin(phase)
        offset[:, b] = w * torch.sin(phase) * torch.cos(phase)
    else:
        corners = torch.tensor([[0.0, 0.0], [1.0, 0.0], [0.5, math.sqrt(3) / 2], [0.0, 0.0]], dtype=torch.float64)
        u = (frequency_hz * t) % 1.0 * 3.0  # which side and how far along it
        side = u.floor().clamp(max=2).long()
        frac = (u - side)[:, None]
        pts = (corners[side] * (1 - frac) + corners[side + 1] * frac) * size_m
        offset[:, a], offset[:, b] = pts[:, 0], pts[:, 1]
    return t, start + offset


def track(plant, controller, times, points, q0, *, dt: float = 0.005, iterations: int = 1,
          limit_aware: bool = True) -> TrackResult:
    """Follow a path from the start posture (see the module docstring).

    Args:
        plant: a Finger or Hand. controller: a G(θ) callable (e.g. :class:`cortex_ik.controllers.DirectController`).
        times: (T,) path times, s, strictly increasing. points: (T, *C, 3) path, metres, base frame.
        q0: (*C, n) start posture, rad.
        dt: control step, s. iterations: DIRECT corrections per control step (≥ 1).
        limit_aware: plan around joints blocked at a limit.

    Returns:
        :class:`TrackResult` at every control step from 0 to the path's last time.

    Raises:
        ValueError: a bad path, start posture or option.
    """
    check_positive("dt", dt)
    if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1:
        raise ValueError(f"iterations: expected an integer >= 1, got {iterations!r}")
    times, points = check_path(times, points)
    dtype, device = plant.lower.dtype, plant.lower.device
    times, points = times.to(dtype=dtype, device=device), points.to(dtype=dtype, device=device)
    q = as_float_tensor("q0", q0).to(dtype=dtype, device=device)
    check_finite("q0", q)
    q = plant.clamp(q)[None]  # (1, *C, n)
    if points.ndim == 2 and plant.chain_shape:
        raise ValueError(f"path: a hand needs one path per finger, (T, {plant.chain_shape[0]}, 3)")
    rate = LimitAware(controller, plant).rate if limit_aware else (
        lambda q, e: (controller(q) @ e[..., None])[..., 0])
    grid = torch.arange(0.0, float(times[-1]) + dt / 2, dt, dtype=dtype, device=device)
    desired = interpolate(times, points, grid)  # (S, *C, 3)
    x = plant.fk(q)
    qs, xs = [q[0]], [x[0]]
    for k in range(1, grid.numel()):
        goal = desired[k][None]
        for _ in range(iterations):
            q = plant.clamp(q + rate(q, goal - x))
            x = plant._fk(q)
        qs.append(q[0])
        xs.append(x[0])
    q_all, x_all = torch.stack(qs), torch.stack(xs)
    return TrackResult(t=grid, q=q_all, x=x_all, target=desired, error_mm=(x_all - desired).norm(dim=-1) * 1000)
