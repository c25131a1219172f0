"""Numeric measures of human-like reaching kinematics for one sampled fingertip movement.

Human point-to-point reaches (Gentili et al. 2011, Fig. 3; Morasso 1981; Flash & Hogan 1985) show
three regularities that these functions quantify:

* a sigmoid displacement along the start→end line (:func:`normalised_displacement`, :func:`sigmoid_fit`);
* a single-peaked, roughly symmetric bell-shaped tangential speed (:func:`tip_speed`, :func:`speed_peaks`);
* a nearly straight, only slightly curved path (:func:`path_curvature`).

All functions are pure: numpy arrays (or torch tensors, converted with ``np.asarray(t.detach().cpu())``) in,
numpy arrays or plain Python ``float`` / ``int`` / ``bool`` out. Units are SI: times in seconds, positions in
metres. ``t`` is always the (T,) sample times, strictly increasing (non-uniform spacing is allowed), and
``x`` the (T, 3) fingertip positions. Every public function validates its inputs and raises ``ValueError``
naming the argument, what was expected and what was received.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = [
    "MIN_LENGTH_M",
    "normalised_displacement",
    "path_curvature",
    "sigmoid_fit",
    "speed_peaks",
    "summarise",
    "summarise_batch",
    "tip_acceleration",
    "tip_speed",
]

MIN_LENGTH_M = 1e-9
"""Start→end distances below this (metres) count as "no net displacement" (degenerate movement)."""

_MIN_SAMPLES = 3


# ----------------------------------------------------------------------------------------------------------
# input handling
# ----------------------------------------------------------------------------------------------------------


def _to_float_array(name: str, value: Any) -> np.ndarray:
    """Return ``value`` as a float64 numpy array; torch tensors are detached and moved to the CPU."""
    if hasattr(value, "detach") and hasattr(value, "cpu"):  # torch.Tensor without importing torch
        value = np.asarray(value.detach().cpu())
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:  # pragma: no cover - ragged input on old numpy
        raise ValueError(f"{name}: expected a real-valued array, got {type(value).__name__}") from exc
    if (
        arr.dtype == bool
        or np.iscomplexobj(arr)
        or not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer))
    ):
        raise ValueError(f"{name}: expected a real-valued numeric array, got dtype {arr.dtype}")
    return arr.astype(np.float64, copy=False)


def _check_finite(name: str, arr: np.ndarray) -> None:
    bad = ~np.isfinite(arr)
    if bad.any():
        n = int(bad.sum())
        raise ValueError(f"{name}: expected finite values, got {n} NaN/inf entr{'y' if n == 1 else 'ies'}")


def _check_times(t: Any) -> np.ndarray:
    t = _to_float_array("t", t)
    if t.ndim != 1:
        raise ValueError(f"t: expected shape (T,) of sample times in seconds, got shape {t.shape}")
    if t.shape[0] < _MIN_SAMPLES:
        raise ValueError(f"t: expected at least {_MIN_SAMPLES} samples, got shape {t.shape}")
    _check_finite("t", t)
    dt = np.diff(t)
    if not (dt > 0).all():
        i = int(np.argmax(dt <= 0))
        raise ValueError(
            f"t: expected strictly increasing times, got t[{i}]={float(t[i])!r} "
            f"followed by t[{i + 1}]={float(t[i + 1])!r}"
        )
    return t


def _check_positions(x: Any, name: str = "x") -> np.ndarray:
    x = _to_float_array(name, x)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(
            f"{name}: expected shape (T, 3) of fingertip positions in metres, got shape {x.shape}"
        )
    if x.shape[0] < _MIN_SAMPLES:
        raise ValueError(f"{name}: expected at least {_MIN_SAMPLES} samples, got shape {x.shape}")
    _check_finite(name, x)
    return x


def _check_pair(t: Any, x: Any) -> tuple[np.ndarray, np.ndarray]:
    t = _check_times(t)
    x = _check_positions(x)
    if t.shape[0] != x.shape[0]:
        raise ValueError(
            f"x: expected {t.shape[0]} samples to match t of shape {t.shape}, got shape {x.shape}"
        )
    return t, x


def _check_fraction(name: str, value: Any, *, allow_zero: bool = True) -> float:
    ok_type = isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)
    v = float(value) if ok_type else float("nan")
    lo_ok = v >= 0.0 if allow_zero else v > 0.0
    if not (ok_type and math.isfinite(v) and lo_ok and v < 1.0):
        lo = "[0" if allow_zero else "(0"
        raise ValueError(f"{name}: expected a number in {lo}, 1), got {value!r}")
    return v


# ----------------------------------------------------------------------------------------------------------
# derivatives
# ----------------------------------------------------------------------------------------------------------


def _velocity(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    # Second-order central differences inside, second-order one-sided at the ends (exact for quadratics).
    return np.gradient(x, t, axis=0, edge_order=2)


def tip_speed(t: Any, x: Any) -> np.ndarray:
    """Tangential speed of the fingertip.

    Args:
        t: (T,) sample times in seconds, strictly increasing, T >= 3.
        x: (T, 3) fingertip positions in metres.

    Returns:
        (T,) speed ``|dx/dt|`` in m/s, from second-order central differences (``np.gradient`` with the
        sample times, second-order one-sided differences at the two ends).

    Raises:
        ValueError: on wrong shapes, mismatched lengths, fewer than 3 samples, non-finite values or
            non-increasing times.
    """
    t, x = _check_pair(t, x)
    return np.linalg.norm(_velocity(t, x), axis=1)


def tip_acceleration(t: Any, x: Any, *, tangential: bool = False) -> np.ndarray:
    """Fingertip acceleration: magnitude of the acceleration vector, or signed tangential acceleration.

    Args:
        t: (T,) sample times in seconds, strictly increasing, T >= 3.
        x: (T, 3) fingertip positions in metres.
        tangential: if False (default) return ``|d²x/dt²|`` (>= 0). If True return the signed rate of change
            of speed ``d|v|/dt`` — positive while speeding up, negative while braking.

    Returns:
        (T,) acceleration in m/s², both derivatives taken by ``np.gradient`` with the sample times.

    Raises:
        ValueError: as :func:`tip_speed`.
    """
    t, x = _check_pair(t, x)
    v = _velocity(t, x)
    if tangential:
        return np.gradient(np.linalg.norm(v, axis=1), t, edge_order=2)
    return np.linalg.norm(np.gradient(v, t, axis=0, edge_order=2), axis=1)


# ----------------------------------------------------------------------------------------------------------
# displacement profile
# ----------------------------------------------------------------------------------------------------------


def normalised_displacement(x: Any) -> np.ndarray:
    """Progress along the start→end line, 0 at the first sample and 1 at the last.

    ``s_k = (x_k - x_0) · (x_end - x_0) / |x_end - x_0|²`` — the displacement projected on the straight
    start→end direction divided by the total. Overshoot gives values above 1, backward motion below 0.

    Args:
        x: (T, 3) fingertip positions in metres, T >= 3.

    Returns:
        (T,) dimensionless normalised displacement.

    Raises:
        ValueError: on bad shapes or non-finite values, or when the start→end distance is below
            ``MIN_LENGTH_M`` (no net displacement to normalise by).
    """
    x = _check_positions(x)
    d = x[-1] - x[0]
    length = float(np.linalg.norm(d))
    if length < MIN_LENGTH_M:
        raise ValueError(
            f"x: expected a net start→end displacement of at least {MIN_LENGTH_M} m, got {length!r} m"
        )
    return (x - x[0]) @ d / (length * length)


def _logistic(t: np.ndarray, t0: float, tau: float) -> np.ndarray:
    # Numerically stable 1 / (1 + exp(-(t - t0) / tau)).
    return 0.5 * (1.0 + np.tanh(0.5 * (t - t0) / tau))


def sigmoid_fit(t: Any, x: Any, *, n_grid: int = 41, n_steps: int = 30) -> dict[str, float]:
    """Least-squares logistic fit to the normalised displacement, and its goodness of fit.

    Fits ``s(t) = 1 / (1 + exp(-(t - t0) / tau))`` to :func:`normalised_displacement` by minimising the sum
    of squared residuals over (t0, tau): a coarse grid (``n_grid`` centres ``t0`` spread over the sampled
    interval × ``n_grid`` time constants ``tau`` log-spaced from duration/1000 to the duration), then up to
    ``n_steps`` damped Gauss-Newton (Levenberg-Marquardt) steps in (t0, log tau) that are kept only when
    they lower the error. numpy only.

    Args:
        t: (T,) sample times in seconds, strictly increasing, T >= 3.
        x: (T, 3) fingertip positions in metres with a non-zero start→end displacement.
        n_grid: grid points per parameter (>= 2).
        n_steps: maximum number of refinement steps (>= 0).

    Returns:
        dict with
            ``r2``: coefficient of determination ``1 - SS_res / SS_tot`` of the best fit (1 = perfect
            sigmoid; a constant-speed ramp scores clearly lower than a minimum-jerk reach);
            ``t0_s``: fitted midpoint time in seconds;
            ``tau_s``: fitted time constant in seconds (10 %→90 % rise time is ``2 ln 9 · tau``).

    Raises:
        ValueError: as :func:`tip_speed` and :func:`normalised_displacement`, or on bad options.
    """
    t, x = _check_pair(t, x)
    if isinstance(n_grid, bool) or not isinstance(n_grid, (int, np.integer)) or n_grid < 2:
        raise ValueError(f"n_grid: expected an integer >= 2, got {n_grid!r}")
    if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 0:
        raise ValueError(f"n_steps: expected an integer >= 0, got {n_steps!r}")
    s = normalised_displacement(x)
    ss_tot = float(np.sum((s - s.mean()) ** 2))  # > 0: s[0] = 0 and s[-1] = 1

    def sse(t0: float, tau: float) -> float:
        return float(np.sum((_logistic(t, t0, tau) - s) ** 2))

    # coarse grid, one row of centres per time constant (memory O(n_grid · T))
    duration = float(t[-1] - t[0])
    t0_grid = np.linspace(t[0], t[-1], n_grid)
    best = (math.inf, float(t0_grid[0]), duration)
    for tau in np.geomspace(duration * 1e-3, duration, n_grid):
        err = np.sum((_logistic(t[None, :], t0_grid[:, None], tau) - s[None, :]) ** 2, axis=1)
        i = int(np.argmin(err))
        if err[i] < best[0]:
            best = (float(err[i]), float(t0_grid[i]), float(tau))

    # Levenberg-Marquardt refinement on p = (t0, log tau)
    err, t0, log_tau = best[0], best[1], math.log(best[2])
    lam = 1e-3
    for _ in range(n_steps):
        tau = math.exp(log_tau)
        f = _logistic(t, t0, tau)
        r = f - s
        df = f * (1.0 - f)
        jac = np.stack([-df / tau, -df * (t - t0) / tau], axis=1)  # d f / d(t0, log tau)
        jtj = jac.T @ jac
        g = jac.T @ r
        improved = False
        for _ in range(8):
            a = jtj + lam * np.diag(np.diag(jtj) + 1e-12)
            try:
                step = np.linalg.solve(a, -g)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            new_t0, new_log_tau = t0 + float(step[0]), log_tau + float(step[1])
            new_err = sse(new_t0, math.exp(new_log_tau))
            if math.isfinite(new_err) and new_err < err:
                rel = (err - new_err) / max(err, 1e-300)
                err, t0, log_tau = new_err, new_t0, new_log_tau
                lam = max(lam / 10.0, 1e-12)
                improved = True
                break
            lam *= 10.0
        if not improved or rel < 1e-12:
            break

    return {"r2": float(1.0 - err / ss_tot), "t0_s": float(t0), "tau_s": float(math.exp(log_tau))}


# ----------------------------------------------------------------------------------------------------------
# speed profile
# ----------------------------------------------------------------------------------------------------------


def _local_maxima(v: np.ndarray) -> list[int]:
    """Indices of local maxima of ``v``; a flat top counts once (at its middle), boundary samples count
    when higher than their one neighbour run, and a completely flat profile is a single maximum."""
    # collapse runs of equal values
    change = np.flatnonzero(np.diff(v) != 0) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [v.size]])  # exclusive
    vals = v[starts]
    out = []
    for k in range(vals.size):
        left_ok = k == 0 or vals[k - 1] < vals[k]
        right_ok = k == vals.size - 1 or vals[k + 1] < vals[k]
        if left_ok and right_ok:
            out.append(int((starts[k] + ends[k] - 1) // 2))
    return out


def _crossing_time(t: np.ndarray, v: np.ndarray, i_below: int, i_above: int, level: float) -> float:
    """Time where ``v`` crosses ``level`` between neighbouring samples, by linear interpolation."""
    v0, v1 = v[i_below], v[i_above]
    frac = (level - v0) / (v1 - v0) if v1 != v0 else 0.0
    return float(t[i_below] + frac * (t[i_above] - t[i_below]))


def speed_peaks(t: Any, x: Any, *, rel_threshold: float = 0.10, dip_ratio: float = 0.80) -> dict[str, Any]:
    """Count the separated peaks of the speed profile and locate the main one.

    Peak rule:
        1. Candidates are the local maxima of the speed (a flat top counts once; the first/last sample
           counts when the speed falls away from it) whose speed is at least ``rel_threshold × max speed``.
        2. Candidates are scanned in time order. A candidate is a *separate* peak only if the speed between
           it and the previous kept peak dips below ``dip_ratio × min(the two peak speeds)``, i.e. by more
           than 20 % of the smaller peak with the default 0.8. Otherwise the two are one peak (ripple on
           one bump) and the higher of them is kept.

        A smooth minimum-jerk profile therefore counts exactly 1, two submovements separated by a pause
        or a clear dip count 2, and small ripples or numerical noise on one bump do not add peaks.

    Timing:
        Movement onset / offset are the first / last times the speed is at or above
        ``rel_threshold × max speed``, linearly interpolated between samples; when the speed is already
        above the threshold at the first sample (or still above it at the last sample) that sample's time
        is used. ``duration_s = offset_s - onset_s`` and
        ``time_to_peak_ratio = (time of max speed - onset_s) / duration_s`` (0.5 for a symmetric bell,
        < 0.5 for a fast rise and long deceleration tail). Rest periods before and after the reach are
        thus ignored.

    Args:
        t: (T,) sample times in seconds, strictly increasing, T >= 3.
        x: (T, 3) fingertip positions in metres.
        rel_threshold: fraction of the peak speed, in [0, 1), below which maxima are ignored and which
            defines onset and offset.
        dip_ratio: fraction in (0, 1) of the smaller of two peaks that the speed between them must fall
            below for them to count as two peaks.

    Returns:
        dict with ``n_peaks`` (int), ``single_peaked`` (bool, ``n_peaks == 1``), ``peak_speed_mps``,
        ``t_peak_s``, ``onset_s``, ``offset_s``, ``duration_s`` and ``time_to_peak_ratio`` (floats). A
        motionless input (max speed × sampled duration below ``MIN_LENGTH_M``, i.e. only rounding noise)
        gives ``n_peaks = 0``, ``single_peaked = False``, ``peak_speed_mps`` as measured and NaN timings.

    Raises:
        ValueError: as :func:`tip_speed`, or on ``rel_threshold`` / ``dip_ratio`` out of range.
    """
    rel_threshold = _check_fraction("rel_threshold", rel_threshold)
    dip_ratio = _check_fraction("dip_ratio", dip_ratio, allow_zero=False)
    t, x = _check_pair(t, x)
    v = tip_speed(t, x)
    i_max = int(np.argmax(v))
    vmax = float(v[i_max])
    nan = float("nan")
    if vmax * float(t[-1] - t[0]) < MIN_LENGTH_M:  # could not cover even MIN_LENGTH_M: motionless
        return {
            "n_peaks": 0,
            "single_peaked": False,
            "peak_speed_mps": vmax,
            "t_peak_s": nan,
            "onset_s": nan,
            "offset_s": nan,
            "duration_s": nan,
            "time_to_peak_ratio": nan,
        }
    level = rel_threshold * vmax

    kept: list[int] = []
    for c in _local_maxima(v):
        if v[c] < level:
            continue
        if kept:
            prev = kept[-1]
            dip = float(v[prev : c + 1].min())
            if dip >= dip_ratio * min(v[prev], v[c]):  # not separated: merge, keep the higher
                if v[c] > v[prev]:
                    kept[-1] = c
                continue
        kept.append(c)

    above = np.flatnonzero(v >= level)
    first, last = int(above[0]), int(above[-1])
    onset = float(t[0]) if first == 0 else _crossing_time(t, v, first - 1, first, level)
    offset = float(t[-1]) if last == v.size - 1 else _crossing_time(t, v, last + 1, last, level)
    duration = offset - onset
    t_peak = float(t[i_max])
    ratio = (t_peak - onset) / duration if duration > 0 else nan
    return {
        "n_peaks": len(kept),
        "single_peaked": len(kept) == 1,
        "peak_speed_mps": vmax,
        "t_peak_s": t_peak,
        "onset_s": onset,
        "offset_s": offset,
        "duration_s": float(duration),
        "time_to_peak_ratio": float(ratio),
    }


# ----------------------------------------------------------------------------------------------------------
# path shape
# ----------------------------------------------------------------------------------------------------------


def path_curvature(x: Any) -> dict[str, Any]:
    """How far the path bows away from the straight start→end segment.

    The deviation of a sample is its perpendicular distance from the straight line through the first and
    last samples (the component of ``x_k - x_0`` orthogonal to the start→end direction; overshoot along
    the line is not counted as deviation). For a circular arc this maximum is the sagitta.

    Args:
        x: (T, 3) fingertip positions in metres, T >= 3.

    Returns:
        dict with
            ``max_deviation_m``: maximum perpendicular deviation in metres;
            ``length_m``: straight-line start→end distance (chord) in metres;
            ``max_deviation_pct``: ``100 × max_deviation_m / length_m``;
            ``degenerate``: True when ``length_m < MIN_LENGTH_M`` (start and end coincide, e.g. a closed
            loop). There is then no line to measure from: ``max_deviation_m`` is the largest distance from
            the start point and ``max_deviation_pct`` is reported as 0.0 by convention.

    Raises:
        ValueError: on bad shapes or non-finite values.
    """
    x = _check_positions(x)
    rel = x - x[0]
    d = x[-1] - x[0]
    length = float(np.linalg.norm(d))
    if length < MIN_LENGTH_M:
        dev = float(np.linalg.norm(rel, axis=1).max())
        return {"max_deviation_m": dev, "length_m": length, "max_deviation_pct": 0.0, "degenerate": True}
    u = d / length
    perp = rel - np.outer(rel @ u, u)
    dev = float(np.linalg.norm(perp, axis=1).max())
    return {
        "max_deviation_m": dev,
        "length_m": length,
        "max_deviation_pct": float(100.0 * dev / length),
        "degenerate": False,
    }


# ----------------------------------------------------------------------------------------------------------
# summaries
# ----------------------------------------------------------------------------------------------------------


def summarise(t: Any, x: Any, *, rel_threshold: float = 0.10, dip_ratio: float = 0.80) -> dict[str, Any]:
    """All measures for one movement in one flat dict.

    Args:
        t: (T,) sample times in seconds, strictly increasing, T >= 3.
        x: (T, 3) fingertip positions in metres.
        rel_threshold: passed to :func:`speed_peaks`.
        dip_ratio: passed to :func:`speed_peaks`.

    Returns:
        dict with the keys of :func:`speed_peaks` and :func:`path_curvature` plus ``r2``, ``t0_s`` and
        ``tau_s`` from :func:`sigmoid_fit`. For a degenerate movement (start→end distance below
        ``MIN_LENGTH_M``) the sigmoid entries are NaN instead of raising.

    Raises:
        ValueError: as :func:`speed_peaks`.
    """
    t, x = _check_pair(t, x)
    out: dict[str, Any] = {}
    out.update(speed_peaks(t, x, rel_threshold=rel_threshold, dip_ratio=dip_ratio))
    out.update(path_curvature(x))
    if out["degenerate"]:
        out.update({"r2": float("nan"), "t0_s": float("nan"), "tau_s": float("nan")})
    else:
        out.update(sigmoid_fit(t, x))
    return out


def _mean_sd(values: list[float]) -> tuple[float, float]:
    arr = np.asarray(values, dtype=np.float64)
    arr = arr[np.isfinite(arr)]
    if arr.size == 0:
        return float("nan"), float("nan")
    return float(arr.mean()), float(arr.std())


def summarise_batch(
    t: Any, xs: Any, *, rel_threshold: float = 0.10, dip_ratio: float = 0.80
) -> dict[str, Any]:
    """Measures for a batch of movements sampled at the same times, with aggregates.

    Args:
        t: (T,) sample times in seconds shared by all movements, strictly increasing, T >= 3.
        xs: (T, B, 3) fingertip positions in metres of B movements, B >= 1.
        rel_threshold: passed to :func:`speed_peaks`.
        dip_ratio: passed to :func:`speed_peaks`.

    Returns:
        dict with
            ``n_movements``: B;
            ``per_movement``: dict mapping every key of :func:`summarise` to a length-B list;
            ``share_single_peaked``: fraction of movements with ``single_peaked``;
            ``r2_mean`` / ``r2_sd``, ``time_to_peak_ratio_mean`` / ``time_to_peak_ratio_sd``,
            ``max_deviation_pct_mean`` / ``max_deviation_pct_sd``: mean and population SD (ddof = 0)
            over the movements, ignoring NaN entries (degenerate or motionless movements); NaN when no
            entry is finite.

    Raises:
        ValueError: on wrong shapes (``xs`` not (T, B, 3), B = 0, length mismatch with ``t``), non-finite
            values, non-increasing times or bad options.
    """
    t = _check_times(t)
    xs = _to_float_array("xs", xs)
    if xs.ndim != 3 or xs.shape[2] != 3 or xs.shape[1] < 1:
        raise ValueError(f"xs: expected shape (T, B, 3) with B >= 1, got shape {xs.shape}")
    if xs.shape[0] != t.shape[0]:
        raise ValueError(
            f"xs: expected {t.shape[0]} samples to match t of shape {t.shape}, got shape {xs.shape}"
        )
    _check_finite("xs", xs)
    rows = [
        summarise(t, xs[:, b], rel_threshold=rel_threshold, dip_ratio=dip_ratio) for b in range(xs.shape[1])
    ]
    per = {k: [row[k] for row in rows] for k in rows[0]}
    out: dict[str, Any] = {
        "n_movements": len(rows),
        "per_movement": per,
        "share_single_peaked": float(np.mean(per["single_peaked"])),
    }
    for key in ("r2", "time_to_peak_ratio", "max_deviation_pct"):
        out[f"{key}_mean"], out[f"{key}_sd"] = _mean_sd(per[key])
    return out
