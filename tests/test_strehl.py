"""Strehl ratio: Marechal and jitter terms against PSFs computed by FFT, the bench estimator."""

import math
import warnings

import numpy as np
import pytest

import lqgdesign as lq
from lqgdesign.analysis import (
    marechal_strehl,
    strehl,
    strehl_from_psf,
    tip_tilt_strehl,
)

N_PUPIL, PAD = 128, 4                        # pupil samples across, zero padding factor


def _pupil():
    x = (np.arange(N_PUPIL) - (N_PUPIL - 1) / 2) / (N_PUPIL / 2)
    X, Y = np.meshgrid(x, x)
    return (X**2 + Y**2 <= 1.0).astype(float)


def _psf(pupil, phase):
    field = np.zeros((PAD * N_PUPIL, PAD * N_PUPIL), complex)
    field[:N_PUPIL, :N_PUPIL] = pupil * np.exp(1j * phase)
    return np.abs(np.fft.fft2(field)) ** 2


@pytest.mark.parametrize("rms_rad", [0.1, 0.3, 0.5])
def test_marechal_against_an_fft_psf(rms_rad):
    # a random high-order phase screen (white noise smoothed over ~3 pupil samples, so many
    # independent cells) scaled to rms_rad over the pupil: the Strehl of its PSF is exp(-s^2)
    # to within ~1 % for such screens (the large-N limit of the Marechal approximation)
    pupil = _pupil()
    rng = np.random.default_rng(0)
    k = np.fft.fftfreq(N_PUPIL)
    K = np.hypot(*np.meshgrid(k, k))
    screen = np.real(np.fft.ifft2(np.fft.fft2(rng.standard_normal((N_PUPIL, N_PUPIL)))
                                  * np.exp(-(K / 0.1) ** 2)))
    inside = pupil > 0
    screen -= screen[inside].mean()
    screen *= rms_rad / screen[inside].std()
    sr = _psf(pupil, screen).max() / _psf(pupil, 0 * screen).max()
    lam = 2.2e-6
    nm = rms_rad * lam / (2 * math.pi) * 1e9
    assert marechal_strehl(nm, wavelength=lam) == pytest.approx(math.exp(-rms_rad**2), rel=1e-12)
    assert sr == pytest.approx(math.exp(-rms_rad**2), rel=0.015)


@pytest.mark.parametrize("sigma_lod", [0.05, 0.1, 0.2])
def test_jitter_term_against_a_jittered_fft_psf(sigma_lod):
    # the diffraction-limited PSF blurred by a Gaussian jitter of sigma (per axis, in lambda/D):
    # its OTF times exp(-2 pi^2 sigma^2 |f|^2). The formula takes the Airy core as Gaussian;
    # against the exact blurred Airy peak it is off by 5e-5 at sigma = 0.05 lambda/D, 5e-4
    # at 0.1 and 0.5 % at 0.2 (jitter Strehl 0.83; 1.9 % at 0.3)
    pupil = _pupil()
    psf = _psf(pupil, 0 * pupil)
    n = psf.shape[0]
    f = np.fft.fftfreq(n) * PAD            # cycles per lambda/D (pixels are lambda/D / PAD)
    F2 = f[:, None] ** 2 + f[None, :] ** 2
    blurred = np.real(np.fft.ifft2(np.fft.fft2(psf) * np.exp(-2 * np.pi**2 * sigma_lod**2 * F2)))
    sr = blurred.max() / psf.max()
    lam, D = 2.2e-6, 38.5
    lod = lam / D * lq.disturbances.MAS_PER_RAD
    got = tip_tilt_strehl((sigma_lod * lod) ** 2, wavelength=lam, diameter=D)
    assert got == pytest.approx(sr, rel=1e-3 if sigma_lod <= 0.1 else 0.01)


def test_strehl_is_the_product_and_the_scenario_uses_it():
    sc = lq.scenarios.micado("atm", duration=1.0, seed=0)
    var = np.array([4.0, 9.0])
    np.testing.assert_allclose(sc.tip_tilt_strehl(var),
                               tip_tilt_strehl(var, wavelength=sc.psf_wavelength,
                                               diameter=sc.diameter), rtol=1e-15)
    assert strehl(100.0, 4.0, wavelength=2.2e-6, diameter=38.5) == pytest.approx(
        marechal_strehl(100.0, wavelength=2.2e-6)
        * tip_tilt_strehl(4.0, wavelength=2.2e-6, diameter=38.5), rel=1e-15)
    # the design note's lambda/D: 11.8 mas at 2200 nm on 38.5 m
    assert 2.2e-6 / 38.5 * lq.disturbances.MAS_PER_RAD == pytest.approx(11.79, abs=0.01)


def test_bench_estimator():
    ref = np.zeros((9, 9))
    ref[4, 4] = 2.0
    img = ref * 0.5
    est = strehl_from_psf(img, ref)
    assert est.strehl == pytest.approx(0.5 / 0.85)
    assert est.systematic == pytest.approx(0.0083)
    assert "0.0083" in str(est)
    assert strehl_from_psf(img, ref, transmission=1.0).strehl == pytest.approx(0.5)


@pytest.mark.parametrize("call, match", [
    (lambda: marechal_strehl(-1.0, wavelength=2.2e-6), "wavefront_rms"),
    (lambda: marechal_strehl(np.nan, wavelength=2.2e-6), "wavefront_rms"),
    (lambda: marechal_strehl(1.0, wavelength=0.0), "wavelength"),
    (lambda: tip_tilt_strehl(-1.0, wavelength=2.2e-6, diameter=38.5), "variance"),
    (lambda: tip_tilt_strehl(1.0, wavelength=2.2e-6, diameter=0.0), "diameter"),
    (lambda: strehl_from_psf(np.ones((3, 3)), np.zeros((3, 3))), "psf_ref"),
    (lambda: strehl_from_psf(-np.ones((3, 3)), np.ones((3, 3))), "psf"),
    (lambda: strehl_from_psf(np.ones((3, 3)), np.ones((3, 3)), transmission=1.5), "transmission"),
    (lambda: strehl_from_psf(np.full((3, 3), np.nan), np.ones((3, 3))), "NaN"),
    (lambda: strehl_from_psf(np.ones((3, 3)), np.ones((4, 4))), "same shape"),
])
def test_strehl_bad_input(call, match):
    with pytest.raises(lq.LqgDesignError, match=match):
        call()


def test_extreme_errors_give_the_strehl_limits_without_a_warning():
    # an error of many waves or many lambda/D: exp(-x^2) and 1 / (1 + x^2) at x -> inf are 0
    # (their squares overflow, which numpy used to report as a RuntimeWarning); no error, 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert marechal_strehl(1e300, wavelength=2.2e-6) == 0.0
        assert tip_tilt_strehl(1e308, wavelength=2.2e-6, diameter=38.5) == 0.0
        assert marechal_strehl(0.0, wavelength=1e-300) == 1.0
        np.testing.assert_array_equal(
            strehl([0.0, 1e300], [0.0, 0.0], wavelength=2.2e-6, diameter=38.5), [1.0, 0.0])
    # one value per case, or one for all: broadcast like numpy
    both = strehl([100.0, 200.0], 4.0, wavelength=2.2e-6, diameter=38.5)
    np.testing.assert_allclose(both, [strehl(100.0, 4.0, wavelength=2.2e-6, diameter=38.5),
                                      strehl(200.0, 4.0, wavelength=2.2e-6, diameter=38.5)],
                               rtol=1e-15)


def test_bench_estimator_on_real_images_of_any_scale():
    # the estimator is a ratio of peaks: the same two FFT images in any units give the same
    # Strehl (the peaks of a 0.3 rad screen over the flat pupil's, over T), while their
    # flux differs by the 1e250 and 1e-250 factors
    pupil = _pupil()
    rng = np.random.default_rng(2)
    screen = 0.3 * rng.standard_normal(pupil.shape) * pupil
    img, ref = _psf(pupil, screen), _psf(pupil, 0 * screen)
    expected = img.max() / ref.max() / 0.85
    for scale in (1e-250, 1.0, 1e250):
        assert strehl_from_psf(img * scale, ref * scale).strehl == pytest.approx(expected,
                                                                                 rel=1e-14)
