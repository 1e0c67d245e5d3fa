"""Pyramid WFS tip-tilt noise: photon budget, 1/flux and 1/flux^2 regimes, calibration."""

from __future__ import annotations

import numpy as np
import pytest

from lqgdesign.disturbances import MAS_PER_RAD, PyramidNoise
from lqgdesign.errors import LqgDesignError

MAGS = np.arange(9.25, 17.26, 1.0)       # the MICADO study's range


def test_photon_budget_by_hand():
    n = PyramidNoise()
    # 7e7 ph/s/m^2/nm * 300 nm * 10^(-0.4 m) * pi/4 38.5^2 (1 - 0.28^2) m^2 * 0.3 / 500 Hz
    area = np.pi / 4 * 38.5**2 * (1 - 0.28**2)
    expected = 7e7 * 300 * 10 ** (-0.4 * 13.25) * area * 0.3 / 500
    np.testing.assert_allclose(n.photons(13.25), expected, rtol=1e-12)
    r_mod = 4 * 700e-9 / 38.5 * MAS_PER_RAD
    n_pix = 4 * np.pi / 4 * 96**2 * (1 - 0.28**2)
    var = (np.pi * r_mod / 2) ** 2 * (2.0 / expected + n_pix * 0.3**2 / expected**2)
    np.testing.assert_allclose(n.variance(13.25), var, rtol=1e-12)


def test_photon_noise_regime_scales_as_one_over_flux():
    n = PyramidNoise(read_noise=0.0)
    var = n.variance(MAGS)
    # 1 magnitude = flux / 10^0.4: variance x 10^0.4 exactly without read noise
    np.testing.assert_allclose(var[1:] / var[:-1], 10**0.4, rtol=1e-12)
    # with the default read noise the bright end is still photon limited (within 1%)
    d = PyramidNoise().variance(MAGS)
    np.testing.assert_allclose(d[1] / d[0], 10**0.4, rtol=0.01)


def test_read_noise_floor_scales_as_one_over_flux_squared():
    n = PyramidNoise(read_noise=3.0)
    m = np.array([19.0, 20.0, 21.0])
    var = n.variance(m)
    # read term / photon term = n_pix s^2 / (F^2 N) > 200 at m >= 19: slope 10^0.8 within 1%
    np.testing.assert_allclose(var[1:] / var[:-1], 10**0.8, rtol=0.01)
    # the default detector: the local exponent of var vs flux moves from -1 toward -2
    d = PyramidNoise().variance(MAGS)
    exponent = -np.diff(np.log(d)) / (0.4 * np.log(10))
    assert exponent[0] < -0.99 and exponent[-1] < -1.3
    assert np.all(np.diff(exponent) < 0)


def test_calibration_point_scales_the_curve():
    base = PyramidNoise()
    cal = PyramidNoise(calibration=(13.25, 0.5))
    np.testing.assert_allclose(cal.variance(13.25), 0.25, rtol=1e-12)
    np.testing.assert_allclose(cal.variance(MAGS) / base.variance(MAGS),
                               0.25 / base.variance(13.25), rtol=1e-12)


def test_noise_series():
    n = PyramidNoise()
    w = n.series(200_000, 15.25, seed=4)
    assert w.shape == (200_000, 2)
    # sample variance of n Gaussian samples: relative sd sqrt(2/n) = 0.3%; 4 sigma
    np.testing.assert_allclose(w.var(axis=0), n.variance(15.25), rtol=4 * np.sqrt(2 / 2e5))
    np.testing.assert_array_equal(w, n.series(200_000, 15.25, seed=4))


@pytest.mark.parametrize("mag", [np.nan, 30.0, -10.0, "bright"])
def test_bad_magnitude(mag):
    with pytest.raises(LqgDesignError, match="magnitude"):
        PyramidNoise().variance(mag)


@pytest.mark.parametrize("kwargs, name", [
    ({"zero_point": 0.0}, "zero_point"), ({"bandwidth": -1.0}, "bandwidth"),
    ({"wavelength": 0.0}, "wavelength"), ({"throughput": 0.0}, "throughput"),
    ({"throughput": 1.5}, "throughput"), ({"diameter": 0.0}, "diameter"),
    ({"obstruction": 1.0}, "obstruction"), ({"fs": 0.0}, "fs"),
    ({"modulation": -3.0}, "modulation"), ({"read_noise": -0.1}, "read_noise"),
    ({"excess_noise": 0.5}, "excess_noise"), ({"n_subapertures": 0}, "n_subapertures"),
    ({"calibration": (13.0,)}, "calibration"), ({"calibration": (40.0, 1.0)}, "calibration"),
    ({"calibration": (13.0, 0.0)}, "calibration"),
])
def test_bad_parameters(kwargs, name):
    with pytest.raises(LqgDesignError, match=name):
        PyramidNoise(**kwargs)


def test_bad_series_length():
    with pytest.raises(LqgDesignError, match="n_steps"):
        PyramidNoise().series(0, 12.0)
