"""Tests for cortex_ik.metrics on synthetic movements whose answers are known analytically."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from cortex_ik import metrics

START = np.array([0.10, 0.20, 0.30])
DELTA = np.array([0.30, -0.10, 0.20])  # 0.374 m reach
LENGTH = float(np.linalg.norm(DELTA))


def min_jerk(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk position profile s = 10τ³ - 15τ⁴ + 6τ⁵, clamped to [0, 1] outside τ in [0, 1]."""
    tau = np.clip(tau, 0.0, 1.0)
    return 10 * tau**3 - 15 * tau**4 + 6 * tau**5


def straight(s: np.ndarray, start: np.ndarray = START, delta: np.ndarray = DELTA) -> np.ndarray:
    """(T, 3) positions moving a fraction s of delta from start."""
    return start + np.outer(s, delta)


def min_jerk_reach(n: int = 201, duration: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, duration, n)
    return t, straight(min_jerk(t / duration))


def two_submovements(gap: float, n: int = 401, amp2: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Two 0.5 s minimum-jerk submovements along the same line, the second starting `gap` s after the first
    ends (negative gap = overlap); the second has amplitude amp2 relative to the first."""
    t1 = 0.5 + gap
    t = np.linspace(0.0, t1 + 0.5, n)
    s = min_jerk(t / 0.5) + amp2 * min_jerk((t - t1) / 0.5)
    return t, straight(s / (1.0 + amp2))


def rotation(seed: int) -> np.ndarray:
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.diag(r))


# ---------------------------------------------------------------------------------------------------------
# minimum-jerk reach: the human-like reference
# ---------------------------------------------------------------------------------------------------------


def test_min_jerk_reach_is_human_like():
    t, x = min_jerk_reach()
    peaks = metrics.speed_peaks(t, x)
    assert peaks["n_peaks"] == 1
    assert peaks["single_peaked"] is True
    np.testing.assert_allclose(peaks["time_to_peak_ratio"], 0.5, atol=0.01)
    assert metrics.sigmoid_fit(t, x)["r2"] > 0.98
    curv = metrics.path_curvature(x)
    np.testing.assert_allclose(curv["max_deviation_m"], 0.0, atol=1e-12)
    np.testing.assert_allclose(curv["max_deviation_pct"], 0.0, atol=1e-9)
    np.testing.assert_allclose(curv["length_m"], LENGTH, rtol=1e-12)


def test_tip_speed_matches_analytic_min_jerk_speed():
    duration = 0.8
    t, x = min_jerk_reach(n=401, duration=duration)
    tau = t / duration
    expected = LENGTH / duration * (30 * tau**2 - 60 * tau**3 + 30 * tau**4)
    np.testing.assert_allclose(metrics.tip_speed(t, x), expected, atol=1e-3 * expected.max())
    np.testing.assert_allclose(
        metrics.speed_peaks(t, x)["peak_speed_mps"], 1.875 * LENGTH / duration, rtol=1e-4
    )


def test_tip_acceleration_constant_acceleration_is_exact():
    t = np.sort(np.random.default_rng(0).uniform(0.0, 1.0, 50))  # non-uniform sampling
    a = np.array([0.0, 3.0, -4.0])  # |a| = 5 m/s^2
    x = START + 0.5 * np.outer(t**2, a)
    np.testing.assert_allclose(metrics.tip_acceleration(t, x), 5.0, rtol=1e-8)
    # from rest, so speed = 5 t and its rate of change is +5 everywhere
    np.testing.assert_allclose(metrics.tip_acceleration(t, x, tangential=True), 5.0, rtol=1e-8)


def test_tangential_acceleration_sign_follows_speeding_up_then_braking():
    t, x = min_jerk_reach(n=201)
    acc = metrics.tip_acceleration(t, x, tangential=True)
    assert (acc[10:95] > 0).all() and (acc[106:191] < 0).all()
    assert (metrics.tip_acceleration(t, x) >= 0).all()


def test_time_to_peak_ratio_ignores_rest_before_and_after():
    t = np.linspace(0.0, 2.0, 401)
    x = straight(min_jerk((t - 0.3) / 1.0))  # rest 0.3 s, reach 1 s, rest 0.7 s
    peaks = metrics.speed_peaks(t, x)
    np.testing.assert_allclose(peaks["time_to_peak_ratio"], 0.5, atol=0.01)
    np.testing.assert_allclose(peaks["t_peak_s"], 0.8, atol=1e-9)


def test_time_to_peak_ratio_detects_early_peak():
    # time-warped minimum jerk, tau' = tau^0.6: peak speed earlier than mid-movement
    t = np.linspace(0.0, 1.0, 401)
    x = straight(min_jerk((t / 1.0) ** 0.6))
    assert metrics.speed_peaks(t, x)["time_to_peak_ratio"] < 0.4


def test_normalised_displacement_runs_zero_to_one_monotonically():
    t, x = min_jerk_reach()
    s = metrics.normalised_displacement(x)
    assert s.shape == t.shape
    np.testing.assert_allclose([s[0], s[-1]], [0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(s, min_jerk(t), atol=1e-12)
    assert (np.diff(s) >= -1e-15).all()


def test_normalised_displacement_ignores_perpendicular_motion():
    t = np.linspace(0.0, 1.0, 101)
    bow = np.outer(np.sin(np.pi * t), [0.0, 0.0, 0.05])  # sideways bump, start and end on the line
    x = np.outer(t, [0.2, 0.0, 0.0]) + bow
    np.testing.assert_allclose(metrics.normalised_displacement(x), t, atol=1e-12)


# ---------------------------------------------------------------------------------------------------------
# sigmoid fit
# ---------------------------------------------------------------------------------------------------------


def test_sigmoid_fit_recovers_logistic_parameters():
    t = np.linspace(0.0, 1.0, 301)
    x = straight(1.0 / (1.0 + np.exp(-(t - 0.42) / 0.03)))
    fit = metrics.sigmoid_fit(t, x)
    assert fit["r2"] > 0.99999
    np.testing.assert_allclose(fit["t0_s"], 0.42, atol=1e-4)
    np.testing.assert_allclose(fit["tau_s"], 0.03, rtol=1e-3)


def test_constant_speed_has_notably_lower_r2_than_min_jerk():
    t, x_mj = min_jerk_reach()
    x_lin = straight(t)
    r2_mj = metrics.sigmoid_fit(t, x_mj)["r2"]
    r2_lin = metrics.sigmoid_fit(t, x_lin)["r2"]
    assert r2_lin < r2_mj - 0.005
    assert (1.0 - r2_lin) > 4.0 * (1.0 - r2_mj)  # residual variance several times larger


def test_sigmoid_fit_midpoint_tracks_time_shift():
    t = np.linspace(0.0, 2.0, 401)
    fit = metrics.sigmoid_fit(t, straight(min_jerk((t - 0.7) / 1.0)))
    np.testing.assert_allclose(fit["t0_s"], 1.2, atol=1e-3)


# ---------------------------------------------------------------------------------------------------------
# speed peaks
# ---------------------------------------------------------------------------------------------------------


def test_two_submovements_with_pause_count_two_peaks():
    t, x = two_submovements(gap=0.2)
    peaks = metrics.speed_peaks(t, x)
    assert peaks["n_peaks"] == 2
    assert peaks["single_peaked"] is False


def test_overlapping_submovements_with_clear_dip_count_two_peaks():
    # overlap of 0.1 s: speed dips to about a quarter of the peaks between them
    t, x = two_submovements(gap=-0.1)
    v = metrics.tip_speed(t, x)
    mid = v[(t > 0.3) & (t < 0.6)].min()
    assert mid < 0.8 * v.max()  # the dip really is below the documented 80 % rule
    assert metrics.speed_peaks(t, x)["n_peaks"] == 2


def test_heavily_overlapping_submovements_merge_into_one_peak():
    # overlap of 0.2 s: two local maxima, but the dip between them (~82 % of the peaks) stays above 80 %
    t, x = two_submovements(gap=-0.2)
    v = metrics.tip_speed(t, x)
    interior_maxima = np.flatnonzero((v[1:-1] > v[:-2]) & (v[1:-1] > v[2:]))
    assert interior_maxima.size == 2  # the profile does have two bumps ...
    peaks = metrics.speed_peaks(t, x)
    assert peaks["n_peaks"] == 1  # ... that the dip rule merges
    assert metrics.speed_peaks(t, x, dip_ratio=0.9)["n_peaks"] == 2


def test_small_corrective_submovement_respects_rel_threshold():
    t, x = two_submovements(gap=0.2, amp2=0.05)  # second bump ~5 % of the main peak
    assert metrics.speed_peaks(t, x, rel_threshold=0.10)["n_peaks"] == 1
    assert metrics.speed_peaks(t, x, rel_threshold=0.01)["n_peaks"] == 2


def test_ripple_from_noise_does_not_add_peaks():
    t, x = min_jerk_reach(n=401)
    x = x + np.random.default_rng(1).normal(scale=1e-6, size=x.shape)
    assert metrics.speed_peaks(t, x)["n_peaks"] == 1


def test_motionless_input_has_no_peaks():
    t = np.linspace(0.0, 1.0, 11)
    x = np.tile(START, (11, 1))
    peaks = metrics.speed_peaks(t, x)
    assert peaks["n_peaks"] == 0 and peaks["single_peaked"] is False
    assert math.isnan(peaks["time_to_peak_ratio"])


# ---------------------------------------------------------------------------------------------------------
# path curvature
# ---------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("radius, half_angle", [(0.5, 0.2), (0.3, 0.6), (0.25, 1.2)])
def test_circular_arc_deviation_matches_sagitta(radius, half_angle):
    phi = np.linspace(-half_angle, half_angle, 201)  # odd count: the apex is sampled
    arc = np.stack([radius * np.sin(phi), radius * np.cos(phi), np.zeros_like(phi)], axis=1)
    x = START + arc @ rotation(3).T  # arbitrary orientation in 3-D
    chord = 2 * radius * math.sin(half_angle)
    sagitta = radius * (1 - math.cos(half_angle))
    curv = metrics.path_curvature(x)
    np.testing.assert_allclose(curv["max_deviation_pct"], 100 * sagitta / chord, rtol=0.01)
    np.testing.assert_allclose(curv["max_deviation_m"], sagitta, rtol=1e-9)
    np.testing.assert_allclose(curv["length_m"], chord, rtol=1e-12)
    assert curv["degenerate"] is False


def test_overshoot_along_the_line_is_not_deviation():
    s = np.array([0.0, 0.5, 1.1, 1.0])
    curv = metrics.path_curvature(straight(s))
    np.testing.assert_allclose(curv["max_deviation_m"], 0.0, atol=1e-12)


def test_closed_loop_is_degenerate():
    phi = np.linspace(0.0, 2 * np.pi, 41)
    x = START + 0.1 * np.stack([np.cos(phi) - 1, np.sin(phi), np.zeros_like(phi)], axis=1)
    x[-1] = x[0]
    curv = metrics.path_curvature(x)
    assert curv["degenerate"] is True
    assert curv["max_deviation_pct"] == 0.0
    np.testing.assert_allclose(curv["max_deviation_m"], 0.2, rtol=1e-3)
    with pytest.raises(ValueError, match="net start→end displacement"):
        metrics.normalised_displacement(x)
    assert math.isnan(metrics.summarise(np.linspace(0, 1, 41), x)["r2"])


# ---------------------------------------------------------------------------------------------------------
# invariances
# ---------------------------------------------------------------------------------------------------------


@settings(max_examples=20, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    scale=st.floats(0.05, 2.0),
    shift=st.floats(-5.0, 5.0),
    duration=st.floats(0.2, 3.0),
)
def test_shape_measures_are_invariant_to_rigid_motion_scale_and_timing(seed, scale, shift, duration):
    t, x = two_submovements(gap=0.05, amp2=0.6, n=201)
    x = x + np.outer(np.sin(np.pi * t / t[-1]), [0.0, 0.02, 0.0])  # slight curvature
    ref = metrics.summarise(t, x)
    t2 = shift + t * duration
    x2 = np.array([1.0, -2.0, 0.5]) + scale * (x @ rotation(seed).T)
    got = metrics.summarise(t2, x2)
    assert got["n_peaks"] == ref["n_peaks"] == 2
    for key in ("time_to_peak_ratio", "max_deviation_pct", "r2"):
        np.testing.assert_allclose(got[key], ref[key], rtol=1e-6, atol=1e-9, err_msg=key)
    np.testing.assert_allclose(got["peak_speed_mps"], ref["peak_speed_mps"] * scale / duration, rtol=1e-9)


def test_torch_tensors_give_the_same_answers():
    t, x = min_jerk_reach()
    ref = metrics.summarise(t, x)
    got = metrics.summarise(torch.as_tensor(t, dtype=torch.float64), torch.as_tensor(x, dtype=torch.float64))
    assert got == pytest.approx(ref)
    np.testing.assert_allclose(
        metrics.tip_speed(torch.as_tensor(t), torch.as_tensor(x)), metrics.tip_speed(t, x)
    )


# ---------------------------------------------------------------------------------------------------------
# summaries
# ---------------------------------------------------------------------------------------------------------


def test_summarise_returns_plain_python_scalars():
    t, x = min_jerk_reach()
    out = metrics.summarise(t, x)
    for key in (
        "r2",
        "t0_s",
        "tau_s",
        "time_to_peak_ratio",
        "peak_speed_mps",
        "max_deviation_pct",
        "max_deviation_m",
        "length_m",
        "duration_s",
    ):
        assert type(out[key]) is float, key
    assert type(out["n_peaks"]) is int and type(out["single_peaked"]) is bool


def test_summarise_batch_aggregates():
    t = np.linspace(0.0, 1.2, 241)
    one = straight(min_jerk(t / 1.0))
    tb, two = two_submovements(gap=0.2, n=241)
    np.testing.assert_allclose(tb, t)
    side = np.cross(DELTA, [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)  # unit vector perpendicular to the reach
    bent = one + np.outer(np.sin(np.pi * np.clip(t, 0, 1)), 0.03 * side)
    xs = np.stack([one, two, bent], axis=1)  # (T, 3 movements, 3)
    out = metrics.summarise_batch(t, xs)
    assert out["n_movements"] == 3
    per = out["per_movement"]
    assert per["single_peaked"] == [True, False, True]
    assert len(per["r2"]) == 3
    np.testing.assert_allclose(out["share_single_peaked"], 2 / 3)
    for key in ("r2", "time_to_peak_ratio", "max_deviation_pct"):
        np.testing.assert_allclose(out[f"{key}_mean"], np.mean(per[key]), err_msg=key)
        np.testing.assert_allclose(out[f"{key}_sd"], np.std(per[key]), err_msg=key)
    np.testing.assert_allclose(per["max_deviation_pct"][2], 100 * 0.03 / LENGTH, rtol=1e-6)
    assert out["max_deviation_pct_sd"] > 0


# ---------------------------------------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------------------------------------

T5 = np.linspace(0.0, 1.0, 5)
X5 = straight(np.linspace(0.0, 1.0, 5))


@pytest.mark.parametrize(
    "t, x, match",
    [
        (T5, X5[:4], r"x: expected 5 samples .* got shape \(4, 3\)"),
        (T5, np.where(np.arange(15).reshape(5, 3) == 7, np.nan, X5), r"x: expected finite values, got 1 NaN"),
        (np.array([0.0, 0.1, np.inf, 0.3, 0.4]), X5, r"t: expected finite values"),
        (np.array([0.0, 0.2, 0.2, 0.3, 0.4]), X5, r"t: expected strictly increasing .* t\[1\]=0\.2"),
        (np.array([0.0, 0.3, 0.2, 0.4, 0.5]), X5, r"t: expected strictly increasing"),
        (T5[:, None], X5, r"t: expected shape \(T,\) .* got shape \(5, 1\)"),
        (T5, X5[:, :2], r"x: expected shape \(T, 3\) .* got shape \(5, 2\)"),
        (T5, X5.ravel(), r"x: expected shape \(T, 3\) .* got shape \(15,\)"),
        (T5[:2], X5[:2], r"t: expected at least 3 samples, got shape \(2,\)"),
        (T5, X5 > 0.2, r"x: expected a real-valued numeric array, got dtype bool"),
    ],
)
@pytest.mark.parametrize(
    "fn",
    [
        metrics.tip_speed,
        metrics.tip_acceleration,
        metrics.sigmoid_fit,
        metrics.speed_peaks,
        metrics.summarise,
    ],
)
def test_invalid_inputs_raise(fn, t, x, match):
    with pytest.raises(ValueError, match=match):
        fn(t, x)


@pytest.mark.parametrize("fn", [metrics.normalised_displacement, metrics.path_curvature])
def test_position_only_functions_validate(fn):
    with pytest.raises(ValueError, match=r"x: expected at least 3 samples, got shape \(2, 3\)"):
        fn(X5[:2])
    with pytest.raises(ValueError, match=r"x: expected finite values"):
        fn(np.where(X5 > 0.3, np.nan, X5))
    with pytest.raises(ValueError, match=r"x: expected shape \(T, 3\)"):
        fn(X5[None])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"rel_threshold": 1.0}, r"rel_threshold: expected a number in \[0, 1\), got 1\.0"),
        ({"rel_threshold": -0.1}, r"rel_threshold: .* got -0\.1"),
        ({"rel_threshold": float("nan")}, r"rel_threshold: .* got nan"),
        ({"dip_ratio": 0.0}, r"dip_ratio: expected a number in \(0, 1\), got 0\.0"),
    ],
)
def test_invalid_speed_peak_options_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        metrics.speed_peaks(T5, X5, **kwargs)


def test_summarise_batch_validates_shapes():
    t, x = min_jerk_reach(n=11)
    with pytest.raises(ValueError, match=r"xs: expected shape \(T, B, 3\) .* got shape \(11, 3\)"):
        metrics.summarise_batch(t, x)
    with pytest.raises(ValueError, match=r"xs: expected 10 samples .* got shape \(11, 2, 3\)"):
        metrics.summarise_batch(t[:10], np.stack([x, x], axis=1))
    with pytest.raises(ValueError, match=r"xs: expected finite values"):
        metrics.summarise_batch(t, np.stack([x, np.full_like(x, np.nan)], axis=1))
