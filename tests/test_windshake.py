"""Windshake: the ELT table, its continuation, scaling, and series that reproduce it."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from astropy.io import fits
from scipy import signal

from lqgdesign.disturbances import MAS_PER_RAD, Windshake
from lqgdesign.errors import DataFileError, LqgDesignError

SHARED = Path("/work/shared/data/elt_windshake_psd_8ms.fits")
D = 38.5


def raw_table():
    path = SHARED if SHARED.exists() else (
        Path(__file__).parents[1] / "lqgdesign" / "data" / "elt_windshake_psd_8ms.fits")
    return fits.getdata(path).astype(float)


def test_default_table_and_units():
    ws = Windshake.elt()
    raw = raw_table()
    assert ws.freqs.size == 1000 and ws.freqs[0] == 0.25 and ws.freqs[-1] == 250.0
    conv = (4e-9 / D * MAS_PER_RAD) ** 2                    # nm of Noll coefficient -> mas
    np.testing.assert_allclose(ws.values, raw[1:].T * conv, rtol=1e-12)
    # README: ~390 nm and ~10.4 um rms as the rectangle sum df * sum(S)
    rect = np.sqrt(0.25 * raw[1:].sum(axis=1))
    assert abs(rect[0] - 390) < 2 and abs(rect[1] / 1e3 - 10.4) < 0.05


def test_continuation_below_and_above_the_table():
    ws = Windshake.elt()
    first = ws.psd([ws.freqs[0]])
    np.testing.assert_array_equal(ws.psd([0.0, 0.1, 0.2]), np.repeat(first, 3, axis=0))
    np.testing.assert_array_equal(ws.psd([250.5, 1e3]), 0.0)
    # variance is the integral of that continuous PSD (fine-grid check, independent)
    f = np.linspace(0, 260, 2_080_001)
    np.testing.assert_allclose(ws.variance(), np.trapezoid(ws.psd(f), f, axis=0), rtol=1e-6)


def test_scaling_to_an_rms():
    ws = Windshake.elt()
    scaled = ws.scaled_to(96.0)
    assert abs(scaled.rms() - 96.0) < 1e-9
    assert abs(np.sqrt(np.mean(scaled.variance())) - 96.0) < 1e-9
    # one factor for both axes: the tip/tilt ratio is kept
    ratio = scaled.values[ws.values > 0] / ws.values[ws.values > 0]
    np.testing.assert_allclose(ratio, ratio[0], rtol=1e-12)
    np.testing.assert_allclose(ws.scaled(2.0).variance(), 4 * ws.variance(), rtol=1e-12)


def mean_square_sigma(psd, n):
    """Standard deviation of the mean square of n samples of the FFT synthesis on psd's
    grid (period P): (2 / n^2) sum_|tau|<n (n - |tau|) gamma(tau)^2, gamma circular."""
    P = 2 * (psd.freqs.size - 1)
    gam = np.fft.irfft(P * psd.fs * psd.values / 2, n=P, axis=0) / P
    tau = np.arange(1, n)
    var = 2 / n**2 * (n * gam[0] ** 2 + 2 * np.sum((n - tau)[:, None] * gam[tau] ** 2, axis=0))
    return np.sqrt(var)


def test_series_reproduces_the_table_psd_and_rms():
    fs, n = 500.0, 2**19                                    # 1049 s
    ws = Windshake.elt()
    x = ws.series(n, fs=fs, seed=3)
    p = ws.sampled_psd(fs=fs, n_grid=2 * n)                  # the series' own PSD table
    # rms: the mean square at 4 sigma of its exact sampling distribution
    sigma = mean_square_sigma(p, n)
    assert np.all(np.abs(np.mean(x**2, axis=0) - p.variance()) < 4 * sigma)
    # sampled PSD = table up to frame averaging (sinc^2 > 0.99 below 20 Hz at 500 Hz)
    np.testing.assert_allclose(p.variance(), ws.variance(), rtol=1e-3)
    # Welch (Hann, 2^14 samples = 0.03 Hz resolution, no detrending) against its exact
    # expectation: the table's covariance gamma times the window's autocorrelation,
    # Fourier transformed (this accounts for leakage at the table's steep edges). Each
    # Welch bin has relative variance ~1/K over K segments; neighbouring Hann bins are
    # correlated, counted as a factor 2: var(band) = 2 sum E_k^2 / K. 4 sigma + 1%.
    L = 2**14
    fw, pw = signal.welch(x, fs=fs, nperseg=L, detrend=False, axis=0)
    P = 2 * (p.freqs.size - 1)
    gam = np.fft.irfft(P * fs * p.values / 2, n=P, axis=0) / P
    w = signal.get_window("hann", L)
    rw = np.correlate(w, w, mode="full")[L - 1:] / np.sum(w**2)     # lags 0 .. L-1
    c = np.zeros((2 * L, 2))
    c[:L] = gam[:L] * rw[:, None]
    c[L + 1:] = c[1:L][::-1]                                        # negative lags
    expected = 2 / fs * np.real(np.fft.fft(c, axis=0))[0 : L + 1 : 2]   # at k fs / L
    K = 2 * n // L - 1
    for lo, hi in [(0.0, 0.5), (0.5, 1.0), (1.0, 2.0), (2.0, 5.0), (5.0, 10.0), (10.0, 30.0)]:
        m = (fw >= lo) & (fw < hi)
        ratio = pw[m].sum(axis=0) / expected[m].sum(axis=0)
        tol = 4 * np.sqrt(2 * np.sum(expected[m] ** 2, axis=0) / K) / expected[m].sum(axis=0)
        tol = tol + 0.01
        assert np.all(np.abs(ratio - 1) < tol), (lo, hi, ratio, tol)
    # and the expectation is the table itself where the table is smooth on 0.1 Hz
    m = (fw >= 2.0) & (fw < 30.0)
    np.testing.assert_allclose(expected[m].sum(axis=0),
                               p.values[(p.freqs >= 2) & (p.freqs < 30)].sum(axis=0)
                               * (p.freqs[1] / fw[1]), rtol=0.02)


def write_fits(path, data):
    fits.PrimaryHDU(np.asarray(data, dtype=np.float32)).writeto(path, overwrite=True)
    return path


def test_unreadable_fits(tmp_path):
    bad = tmp_path / "garbage.fits"
    bad.write_bytes(b"this is not a FITS file" * 200)
    with pytest.raises(DataFileError, match="path"):
        Windshake.from_fits(bad)
    with pytest.raises(DataFileError, match="path"):
        Windshake.from_fits(tmp_path / "missing.fits")


def test_wrong_shape_fits(tmp_path):
    path = write_fits(tmp_path / "shape.fits", np.ones((2, 10)))
    with pytest.raises(DataFileError, match="shape"):
        Windshake.from_fits(path)


def test_nan_table(tmp_path):
    data = np.vstack([np.arange(1, 11) * 0.25, np.ones(10), np.ones(10)])
    data[2, 4] = np.nan
    with pytest.raises(DataFileError, match="NaN"):
        Windshake.from_fits(write_fits(tmp_path / "nan.fits", data))


def test_bad_frequencies_in_fits(tmp_path):
    data = np.vstack([np.r_[0.0, np.arange(1, 10) * 0.25], np.ones(10), np.ones(10)])
    with pytest.raises(DataFileError, match="freqs"):
        Windshake.from_fits(write_fits(tmp_path / "f0.fits", data))


def test_bad_arguments():
    ws = Windshake.elt()
    with pytest.raises(LqgDesignError, match="diameter"):
        Windshake.elt(diameter=0.0)
    with pytest.raises(LqgDesignError, match="rms"):
        ws.scaled_to(-1.0)
    with pytest.raises(LqgDesignError, match="factor"):
        ws.scaled(0.0)
    with pytest.raises(LqgDesignError, match="fs"):
        ws.sampled_psd(fs=0.0)
    with pytest.raises(LqgDesignError, match="n_steps"):
        ws.series(0, fs=500.0)
    with pytest.raises(LqgDesignError, match="values"):
        Windshake([1.0, 2.0], [[1.0, -1.0], [1.0, 1.0]])
    with pytest.raises(LqgDesignError, match="values"):
        Windshake([1.0, 2.0], [[1.0, np.nan], [1.0, 1.0]])


def test_truncated_table_refused_in_one_line(tmp_path):
    # issue 16: a cut copy of the shipped table was read (astropy only warned); now it is
    # refused as a DataFileError of one line, with no warning reaching the caller
    ref = Path(__file__).parents[1] / "lqgdesign" / "data" / "elt_windshake_psd_8ms.fits"
    cut = tmp_path / "cut.fits"
    cut.write_bytes(ref.read_bytes()[:-100])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(DataFileError, match="truncated") as info:
            Windshake.from_fits(cut)
    assert "\n" not in str(info.value)
