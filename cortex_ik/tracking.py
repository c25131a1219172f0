"""Continuous movements: the fingertip follows a path in time, with the path fed forward.

A reach's GO-gated feedback, dθ = g(t) G (x_T − x) dt, lags a moving target by about its speed over g0 (0.6 mm on
a 10 mm circle at 0.5 Hz). Tracking instead feeds the path forward: every control step aims at where the path
will be at the end of the step, with a GO signal that is on from the start at the gain that closes the whole seen
error in one step (g = 1/dt),

    θ ← clamp(θ + G(θ) (x_d(t + dt) − x(θ)))                         (one DIRECT step toward the next sample)

repeated ``iterations`` times per step (vision sampled that many times faster than the 5 ms control step), so the
error left at each sample is about (I − J G)^iterations times the path's displacement over one step.

It is the reaching loop itself (:func:`cortex_ik.reach.rollout`): the path is a
:class:`~cortex_ik.perturb.TargetSchedule`, the loop's settings a step GO signal of gain 1/dt with no settling
before the path's end. Joint limits are handled as in reaching (:class:`cortex_ik.limits.LimitAware`), a batch of
paths is tracked at once, and every perturbation of :mod:`cortex_ik.perturb` applies (a clamp, a tool whose end
follows the path, delayed, noisy or rotated vision...).

Built-in paths (:func:`shape_path`): a circle, a figure eight and a triangle through the start fingertip, in a
plane of the base frame (the y–z plane for the Shadow fingers: their flexion plane).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from cortex_ik._validate import NonFiniteError, as_float_tensor, check_finite, check_int, check_positive

__all__ = ["TrackResult", "track", "shape_path", "SHAPES", "interpolate"]

#: Built-in path shapes.
SHAPES = ("circle", "eight", "triangle")


@dataclass
class TrackResult:
    """A tracked path at the control steps (``B,`` below: a batch axis, there only when a batch was tracked).

    Attributes:
        t: (T,) times, s. q: (T, [B,] *C, n) joint angles, rad. x: (T, [B,] *C, 3) fingertips, metres.
        target: (T, [B,] *C, 3) the path at those times, metres. error_mm: (T, [B,] *C) fingertip–path distance, mm.
    """

    t: torch.Tensor
    q: torch.Tensor
    x: torch.Tensor
    target: torch.Tensor
    error_mm: torch.Tensor

    def rms_mm(self, after_s: float = 0.5) -> torch.Tensor:
        """([B,] *C) RMS of the error over the samples after ``after_s`` seconds, mm."""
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


def track(plant, controller, times, points, q0=None, *, dt: float = 0.005, iterations: int = 1,
          limit_aware: bool = True, perturbations=()) -> TrackResult:
    """Follow a path from the start posture (see the module docstring).

    Args:
        plant: a Finger or Hand. controller: a G(θ) callable (e.g. :class:`cortex_ik.controllers.DirectController`).
        times: (T,) path times, s, strictly increasing. points: (T, *C, 3) one path, or (T, B, *C, 3) a batch of
            paths, metres, base frame.
        q0: (*C, n) or (B, *C, n) start postures, rad (default :func:`cortex_ik.protocol.default_start`).
        dt: control step, s. iterations: DIRECT corrections per control step (≥ 1).
        limit_aware: plan around joints blocked at a limit.
        perturbations: :mod:`cortex_ik.perturb` objects, as in :func:`cortex_ik.reach.reach` (with a tool, its end
            follows the path and ``x`` is the tool end's); the controller is not re-learned.

    Returns:
        :class:`TrackResult` at every control step from 0 to the path's last time; with a batch of paths (or of
        start postures) its tensors have the batch axis after the time axis.

    Raises:
        ValueError: a bad path, start posture, option or perturbation, or a controller whose output drove the
            finger to NaN/inf.
    """
    from cortex_ik.perturb import TargetSchedule, apply_plant_changes
    from cortex_ik.reach import ReachSettings, _controller_error, check_targets, rollout

    check_positive("dt", dt)
    check_int("iterations", iterations)
    times, points = check_path(times, points)
    dtype, device = plant.lower.dtype, plant.lower.device
    times, points = times.to(dtype=dtype, device=device), points.to(dtype=dtype, device=device)
    item = tuple(plant.chain_shape)
    if points.ndim not in (len(item) + 2, len(item) + 3) or tuple(points.shape[points.ndim - 1 - len(item):-1]) != item:
        want = ", ".join(map(str, (*item, 3)))
        raise ValueError(f"path: expected ({times.numel()}, {want}) points" + (" (one path per finger)" if item else "")
                         + f" or ({times.numel()}, B, {want}), got {tuple(points.shape)}")
    grid = torch.arange(0.0, float(times[-1]) + dt / 2, dt, dtype=dtype, device=device)  # (S,)
    desired = interpolate(times, points, grid)  # (S, [B,] *C, 3)
    ahead = torch.arange(1, grid.numel() + 1, device=device).clamp(max=grid.numel() - 1)
    goals = desired[ahead].repeat_interleave(iterations, dim=0)  # (S·iterations, ...): each step's end, held
    path_batch = points.ndim == len(item) + 3
    q0 = None if q0 is None else as_float_tensor("q0", q0)
    start_batch = q0 is not None and q0.ndim == len(item) + 2
    first = goals[0] if path_batch or not start_batch else goals[0].expand(q0.shape[0], *item, 3)
    target, q, _ = check_targets(plant, first, q0)  # (B, *C, 3), (B, *C, n): checked, q clamped to the limits
    single = not (path_batch or start_batch)
    batch = target.shape[0]
    goals = goals.reshape(goals.shape[0], -1, *item, 3).expand(-1, batch, *item, 3)  # (K, B, *C, 3)
    sub_dt = dt / iterations
    duration = max(grid.numel() - 1, 1) * dt
    settings = ReachSettings(dt=sub_dt, max_duration=duration, min_duration=duration, g0=1.0 / sub_dt, beta=0.0,
                             limit_aware=limit_aware)
    perturbations = list(perturbations)
    moving = apply_plant_changes(plant, perturbations) if perturbations else plant
    try:
        qs, xs, _, _, _ = rollout(moving, controller, target, q, settings, exit_check_every=0,  # never settles
                                  perturbations=[TargetSchedule(goals), *perturbations])
    except NonFiniteError as exc:  # the path and q0 are finite, so the controller's output was not
        raise _controller_error(controller) from exc
    q_all = torch.stack(qs[::iterations][: grid.numel()])  # (S, B, *C, n) at the control steps
    x_all = torch.stack(xs[::iterations][: grid.numel()])
    if not bool(torch.isfinite(x_all).all()):  # one check, after the loop
        raise _controller_error(controller)
    desired = desired.reshape(grid.numel(), -1, *item, 3).expand_as(x_all)
    if single:
        q_all, x_all, desired = q_all[:, 0], x_all[:, 0], desired[:, 0]
    return TrackResult(t=grid, q=q_all, x=x_all, target=desired, error_mm=(x_all - desired).norm(dim=-1) * 1000)
