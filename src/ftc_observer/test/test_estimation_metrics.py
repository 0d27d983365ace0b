"""Estimation metrics (ftc_observer.estimation_metrics): RMS, correlation, lag."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from ftc_observer.estimation_metrics import (
    correlation, estimate_lag_s, lagged_correlation, rms_error)

DT = 0.01
T = np.arange(0.0, 10.0, DT)


def test_rms_error_and_correlation_values():
    assert rms_error([1.0, -1.0, 3.0], [0.0, 0.0, 0.0]) == pytest.approx(np.sqrt(11.0 / 3.0))
    assert rms_error(T, T) == 0.0
    s = np.sin(T)
    assert correlation(3.0 * s + 5.0, s) == pytest.approx(1.0, abs=1e-12)  # scale/offset free
    assert correlation(-s, s) == pytest.approx(-1.0, abs=1e-12)
    # sin and cos over whole periods are uncorrelated; 10 s is 1.59 periods of sin(t), so use
    # 2*pi*t over 10 whole periods.
    assert correlation(np.sin(2 * np.pi * T), np.cos(2 * np.pi * T)) == pytest.approx(0, abs=1e-9)


@pytest.mark.parametrize('delay', [0.0, 0.05, 0.12, -0.03, 0.0375])
def test_lag_of_a_delayed_smooth_signal(delay):
    truth = np.sin(2 * np.pi * 0.4 * T) + 0.3 * np.sin(2 * np.pi * 1.1 * T)
    estimate = np.sin(2 * np.pi * 0.4 * (T - delay)) + 0.3 * np.sin(2 * np.pi * 1.1 * (T - delay))
    # Integer-sample delays are found exactly (up to the parabola's rounding); the 3.75 ms
    # sub-sample one through the parabolic refinement to well under a sample (1 ms).
    assert estimate_lag_s(T, estimate, truth, 0.3) == pytest.approx(delay, abs=1e-3)


def test_lag_sign_convention_and_lagged_correlation():
    truth = np.sin(2 * np.pi * 0.5 * T)
    late = np.roll(truth, 5)  # estimate[k] = truth[k - 5]: 50 ms late
    assert lagged_correlation(late[10:], truth[10:], 5) == pytest.approx(1.0, abs=1e-12)
    # The parabola through an exact integer peak moves it by < 1 % of a sample (the lagged
    # correlation is slightly asymmetric because the overlap shrinks with the shift).
    assert estimate_lag_s(T[10:], late[10:], truth[10:], 0.2) == pytest.approx(0.05, abs=1e-4)
    assert estimate_lag_s(T[10:], truth[10:], late[10:], 0.2) == pytest.approx(-0.05, abs=1e-4)


def test_input_validation():
    with pytest.raises(ValueError):
        rms_error([1.0, 2.0], [1.0])
    with pytest.raises(ValueError):
        correlation(np.ones(5), np.arange(5.0))
    with pytest.raises(ValueError):
        rms_error([np.nan], [0.0])
    with pytest.raises(ValueError):
        estimate_lag_s(np.r_[0.0, 0.01, 0.03, 0.04], np.arange(4.0), np.arange(4.0), 0.01)
    with pytest.raises(ValueError):
        estimate_lag_s(T, np.sin(T), np.sin(T), 0.001)  # shorter than one sample


def test_module_does_not_import_rclpy() -> None:
    code = "import sys, ftc_observer.estimation_metrics; assert 'rclpy' not in sys.modules"
    subprocess.run([sys.executable, '-c', code], check=True)
