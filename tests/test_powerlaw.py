"""Tests of armbench.measures.powerlaw: the two-thirds power law and the low-pass filter."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy import signal

from armbench.data import Trajectory
from armbench.measures import power_law
from armbench.measures.powerlaw import (
    COMPLIANCE_MIN,
    FILTER_CUTOFF_HZ,
    FILTER_ORDER,
    FILTER_PAD_PERIODS,
    WINDOWS,
    compliance_scores,
    lowpass,
    powerlaw_reference,
)

A, B = 60.0, 25.0  # ellipse semi-axes [mm]
PERIOD, DURATION, DT = 2.0, 4.0, 0.005  # [s]


def compliant_ellipse(duration=DURATION) -> Trajectory:
    """x = a cos ωt, y = b sin ωt: v = ω (ab)^(1/3) κ^(−1/3), the two-thirds law exactly."""
    t = np.arange(0.0, duration + DT / 2, DT)
    w = 2 * np.pi / PERIOD
    return Trajectory.from_positions(t, np.column_stack((A * np.cos(w * t), B * np.sin(w * t))))


def steady_ellipse() -> Trajectory:
    """The same ellipse, as many turns in the same time, at constant speed."""
    turns = DURATION / PERIOD
    theta = np.linspace(0.0, 2 * np.pi * turns, 200_001)
    dense = np.column_stack((A * np.cos(theta), B * np.sin(theta)))
    s = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(dense, axis=0).T))))
    t = np.arange(0.0, DURATION + DT / 2, DT)
    th = np.interp(s[-1] * t / DURATION, s, theta)
    return Trajectory.from_positions(t, np.column_stack((A * np.cos(th), B * np.sin(th))))


def noisy(traj: Trajectory, sigma: float, seed: int = 0) -> Trajectory:
    rng = np.random.default_rng(seed)
    return Trajectory.from_positions(traj.t, traj.pos + rng.normal(0.0, sigma, traj.pos.shape))


def test_windows_are_0_2_to_2_0_seconds():
    np.testing.assert_allclose(WINDOWS, np.arange(2, 21) / 10)
    assert WINDOWS.shape == (19,)


def test_the_two_thirds_law_ellipse_complies_fully():
    scores = compliance_scores(compliant_ellipse())
    assert scores.shape == WINDOWS.shape
    assert np.all(scores > 0.99)


def test_constant_speed_complies_worse_than_the_law(lasa):
    law, steady = compliance_scores(compliant_ellipse()), compliance_scores(steady_ellipse())
    assert np.all(np.isfinite(steady))
    assert np.all(law > steady + 0.3)
    demos = lasa["Leaf_1"].demos
    reference = powerlaw_reference(demos)
    f_law = power_law(demos[0], compliant_ellipse(), reference=reference)
    f_steady = power_law(demos[0], steady_ellipse(), reference=reference)
    assert f_law > 0 > f_steady
    assert f_law > f_steady + 0.5


@pytest.mark.parametrize("sigma", [0.05, 0.3, 1.0])
def test_white_noise_does_not_raise_the_score(lasa, sigma):
    clean = compliant_ellipse()
    dirty = noisy(clean, sigma)
    s_clean, s_dirty = compliance_scores(clean), compliance_scores(dirty)
    assert np.all(s_dirty <= s_clean + 1e-9)
    reference = powerlaw_reference(lasa["Leaf_1"].demos)
    demo = lasa["Leaf_1"].demos[0]
    assert power_law(demo, dirty, reference=reference) <= power_law(demo, clean, reference=reference)


def test_a_straight_line_has_no_compliance_and_the_measure_is_nan():
    t = np.arange(0.0, 3.0, DT)
    tau = t / t[-1]
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5  # a bell-shaped speed along a line
    line = Trajectory.from_positions(t, np.column_stack((80.0 * s, -60.0 * s)))
    assert np.all(np.isnan(compliance_scores(line)))
    reference = powerlaw_reference([line])
    assert not reference.defined and not reference.ground_truth.any()
    assert math.isnan(power_law(line, line))
    assert math.isnan(power_law(line, compliant_ellipse(), demos=[line]))


def test_windows_longer_than_the_motion_are_nan():
    short = compliant_ellipse(duration=1.0)  # trimmed to its own span: nothing at W > 1 s
    scores = compliance_scores(short)
    assert np.all(scores[WINDOWS <= 0.9] > 0.95)  # a little less: the filter edges weigh more
    assert np.all(np.isnan(scores[WINDOWS > 1.0 + 1e-9]))


def test_a_reproduction_is_scored_on_the_durations_it_has(lasa):
    # F leaves out durations the reproduction is too short for, not the ones it has.
    demos = [compliant_ellipse()]
    short = compliant_ellipse(duration=1.0)
    f = power_law(demos[0], short, demos=demos)
    reference = powerlaw_reference(demos)
    scores = compliance_scores(short)
    use = np.isfinite(scores)
    expected = np.mean((scores[use] - reference.mean[use]) / reference.mean[use])
    assert f == pytest.approx(expected, rel=1e-12)


def test_ground_truth_averages_the_complying_demonstrations_only():
    law, steady = compliant_ellipse(), steady_ellipse()
    reference = powerlaw_reference([law, steady])
    s_law, s_steady = compliance_scores(law), compliance_scores(steady)
    np.testing.assert_array_equal(reference.demo_scores, [s_law, s_steady])
    expected = np.where(s_steady >= COMPLIANCE_MIN, (s_law + s_steady) / 2, s_law)
    np.testing.assert_allclose(reference.mean, expected, rtol=1e-15)
    assert reference.ground_truth.all() and reference.defined
    assert (s_steady < COMPLIANCE_MIN).any()  # the rule was exercised
    # A reproduction identical to the only demonstration changes nothing: F = 0.
    assert power_law(law, law) == 0.0


def test_lowpass_is_scipy_sosfiltfilt_with_a_long_odd_pad():
    rng = np.random.default_rng(3)
    for n, dt in [(400, 0.003), (1500, 0.0052), (3000, 0.002)]:
        t = np.arange(n) * dt
        pos = rng.normal(size=(n, 2)).cumsum(axis=0)
        fs = 1.0 / dt
        sos = signal.butter(FILTER_ORDER, FILTER_CUTOFF_HZ, fs=fs, output="sos")
        pad = math.ceil(FILTER_PAD_PERIODS * fs / FILTER_CUTOFF_HZ)
        expected = signal.sosfiltfilt(sos, pos, axis=0, padlen=pad)
        np.testing.assert_allclose(lowpass(t, pos), expected, rtol=0, atol=1e-10)


def test_lowpass_passes_slow_motion_and_removes_fast_noise():
    t = np.arange(0.0, 4.0, 0.003)
    slow = np.column_stack((30 * np.sin(np.pi * t), 10 * np.cos(0.5 * np.pi * t)))
    fast = 0.5 * np.column_stack((np.sin(2 * np.pi * 40 * t), np.cos(2 * np.pi * 30 * t)))
    out = lowpass(t, slow + fast)
    inner = slice(200, -200)
    np.testing.assert_allclose(out[inner], slow[inner], atol=2e-3)


def test_short_or_still_signals_do_not_crash():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for n in (2, 3, 10):
            t = np.arange(n) * 0.003
            pos = np.column_stack((t, t**2))
            np.testing.assert_array_equal(lowpass(t, pos), pos)  # too short to filter
            assert np.all(np.isnan(compliance_scores(Trajectory.from_positions(t, pos))))
        t = np.arange(500) * 0.003
        still = Trajectory(t, np.ones((500, 2)), np.zeros((500, 2)))
        assert np.all(np.isnan(compliance_scores(still)))
        assert math.isnan(power_law(still, still))


def test_compliance_of_lasa_demonstrations_is_in_range(lasa):
    reference = powerlaw_reference(lasa["Sshape"].demos)
    scores = reference.demo_scores
    assert scores.shape == (7, 19)
    assert np.all((scores[np.isfinite(scores)] >= 0) & (scores[np.isfinite(scores)] <= 1))
    assert reference.ground_truth.all()


def test_median_and_percentile_equal_numpys_to_the_bit():
    from armbench.measures.powerlaw import median, percentile

    rng = np.random.default_rng(3)
    for n in [*range(1, 60), 101, 1000, 1001]:
        for a in (rng.normal(size=n), rng.integers(0, 5, n).astype(float),
                  np.exp(rng.normal(0, 5, n))):
            assert median(a) == np.median(a)
            for q in (0.0, 0.1, 30.0, 50.0, 70.0, 99.9, 100.0):
                assert percentile(a, q) == np.percentile(a, q), (n, q)
    assert np.isnan(median(np.array([1.0, np.nan, 2.0])))
    assert np.isnan(percentile(np.array([1.0, np.nan]), 30.0))
