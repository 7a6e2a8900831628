"""Closed-form checks of the minimum-jerk model, its inversion (Eq. 2) and the weights (Eq. 3)."""

import numpy as np
import pytest

from otpviz.prediction.minjerk import (
    integrate,
    invert_minjerk,
    minjerk_position,
    minjerk_progress,
    minjerk_speed_profile,
    weight_linear,
    weight_quadratic,
)


def test_progress_boundary_values_and_symmetry():
    assert minjerk_progress(0.0) == 0.0
    assert minjerk_progress(1.0) == pytest.approx(1.0, abs=1e-15)
    assert minjerk_progress(0.5) == pytest.approx(0.5, abs=1e-15)
    for s in np.linspace(0, 1, 11):
        assert minjerk_progress(s) + minjerk_progress(1 - s) == pytest.approx(1.0, abs=1e-12)


def test_speed_profile_peaks_at_half_time_with_closed_form_value():
    t = np.linspace(0.0, 1.24, 1241)
    v = np.array([minjerk_speed_profile(ti, 0.0, 1.24, 0.6) for ti in t])
    assert t[np.argmax(v)] == pytest.approx(0.62, abs=1e-3)
    assert v.max() == pytest.approx(1.875 * 0.6 / 1.24, rel=1e-6)


def test_inversion_recovers_end_point_on_exact_trajectory():
    x0, xf = np.array([0.2, 1.1, 0.9]), np.array([0.05, 0.55, 1.1])
    t0, tf = 0.4, 0.4 + 1.24
    for t in np.arange(t0, tf + 1e-9, 1 / 30)[1:]:
        xc = minjerk_position(t, t0, tf, x0, xf)
        np.testing.assert_allclose(invert_minjerk(xc, x0, t, t0, tf), xf, atol=1e-9)
    assert invert_minjerk(x0, x0, t0, t0, tf) is None  # s = 0: the model says nothing


def test_inversion_past_end_time_returns_current_position():
    xc = np.array([0.3, 0.4, 1.0])
    np.testing.assert_allclose(invert_minjerk(xc, np.zeros(3), 2.0, 0.0, 1.24), xc)


@pytest.mark.parametrize(
    "frac, lin, quad",
    [(0.0, 0.0, 0.0), (0.25, 0.25, 0.1), (0.5, 0.5, 0.3), (0.75, 0.75, 0.6), (1.0, 1.0, 1.0)],
)
def test_weights_match_eq3(frac, lin, quad):
    ts, tf = 0.3, 1.5
    t = ts + frac * (tf - ts)
    assert weight_linear(t, ts, tf) == pytest.approx(lin, abs=1e-12)
    assert weight_quadratic(t, ts, tf) == pytest.approx(quad, abs=1e-12)


def test_weights_are_clipped():
    assert weight_linear(0.0, 0.5, 1.0) == 0.0
    assert weight_linear(2.0, 0.5, 1.0) == 1.0
    assert weight_quadratic(2.0, 0.5, 1.0) == 1.0


def test_integrate_is_eq4():
    d, s = np.array([1.0, 2.0, 3.0]), np.array([-1.0, 0.0, 1.0])
    np.testing.assert_allclose(integrate(0.3, d, s), 0.3 * d + 0.7 * s)
