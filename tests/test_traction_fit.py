"""The facet law's root find on k (tdem.traction_fit.loglog_root): the log-log secant that stops
within a tolerance, on closed-form ratios with and without noise."""
import numpy as np
import pytest

from tdem.traction_fit import RATIO_XTOL, loglog_root


def counted(fn):
    calls = []

    def f(x):
        calls.append(x)
        return fn(x)
    return f, calls


def test_power_law_root_in_two_secant_steps():
    # ratio = 0.9 x^0.8: the root of ratio = 13.1 is (13.1 / 0.9)^(1 / 0.8) = 28.5...
    ratio, calls = counted(lambda x: 0.9 * x ** 0.8)
    x, r, slope = loglog_root(ratio, 13.1, 13.0, (2.0, 400.0), 1e-9)
    assert x == pytest.approx((13.1 / 0.9) ** 1.25, rel=1e-8)
    assert r == pytest.approx(13.1, rel=1e-9)
    assert slope == pytest.approx(0.8, rel=1e-9)     # exact on a power law
    # first step with the guessed slope 1, then the exact secant (a line in log-log), then the
    # point within 1e-9 (one more for rounding at most)
    assert 3 <= len(calls) <= 4


def test_stops_at_the_first_point_within_the_tolerance():
    ratio, calls = counted(lambda x: x)
    x, r, _ = loglog_root(ratio, 13.1, 13.0, (2.0, 400.0), 0.01)   # 13 is -0.76 % off
    assert (x, r, calls) == (13.0, 13.0, [13.0])
    x, r, _ = loglog_root(ratio, 13.1, 12.9, (2.0, 400.0), 0.01)   # -1.53 %: one step
    assert x == pytest.approx(13.1, rel=1e-12) and len(calls) == 3


def test_noisy_ratio_within_tolerance_of_the_noiseless_root():
    # the 3D prisms' f_c / f_t: a rising power law with a 1.2 % ripple of period 0.4 % in k,
    # not monotone (Brent's method to 1e-3 in log k dithers on it)
    def fn(x):
        return 0.62 * x ** 1.05 * (1.0 + 0.012 * np.sin(2 * np.pi * np.log(x) / 0.004))
    ratio, calls = counted(fn)
    x, r, _ = loglog_root(ratio, 13.1, 13.0, (2.0, 400.0), 0.01)
    assert abs(r / 13.1 - 1.0) <= 0.01 and r == fn(x)
    root = (13.1 / 0.62) ** (1 / 1.05)               # 18.3: the noiseless root
    assert abs(np.log(x / root)) <= (0.01 + 0.012) / 1.05 + 1e-12
    assert len(calls) <= 5


def test_tolerance_below_the_noise_keeps_the_best_tested_point():
    def fn(x):
        return x * (1.0 + 0.02 * np.sin(2 * np.pi * np.log(x) / 0.0007))
    ratio, calls = counted(fn)
    x, r, _ = loglog_root(ratio, 13.1, 10.0, (2.0, 400.0), 1e-6, evals=8)
    assert len(calls) <= 8
    assert abs(np.log(r / 13.1)) == min(abs(np.log(fn(c) / 13.1)) for c in calls)
    assert abs(np.log(x / 13.1)) < 0.05


def test_target_out_of_reach_names_the_end():
    with pytest.raises(ValueError) as exc:
        loglog_root(lambda x: min(x, 5.0), 13.1, 3.0, (2.0, 8.0), 0.01)
    assert exc.value.args == pytest.approx((8.0, 5.0), rel=1e-12)
    assert RATIO_XTOL > 0
