"""Atmospheric Zernike modes: Noll's variances, Conan's slopes, the tip-tilt model, PSDs."""

import numpy as np
import pytest

import lqgdesign as lq
from lqgdesign.disturbances import (
    Atmosphere,
    AtmosphericTilt,
    ModalAtmosphere,
    Profile,
    noll_indices,
    noll_residual,
    noll_variance,
)

NOLL_DELTA = lq.disturbances.NOLL_RESIDUALS


def test_noll_indices():
    want = {1: (0, 0), 2: (1, 1), 3: (1, 1), 4: (2, 0), 5: (2, 2), 6: (2, 2), 7: (3, 1),
            8: (3, 1), 9: (3, 3), 10: (3, 3), 11: (4, 0), 12: (4, 2), 15: (4, 4), 16: (5, 1),
            21: (5, 5), 22: (6, 0)}
    for j, nm in want.items():
        assert noll_indices(j) == nm
    with pytest.raises(lq.LqgDesignError, match="j"):
        noll_indices(0)


def test_variances_against_noll_table():
    # each mode's variance is the drop of Delta_J; the table prints Delta_2 and Delta_3
    # to 3 decimals (a drop then carries up to 1e-3 of rounding), the others to 4 (and
    # carry accumulated rounding of a few units, so 3e-4)
    for j in range(2, len(NOLL_DELTA) + 1):
        drop = NOLL_DELTA[j - 2] - NOLL_DELTA[j - 1]
        assert noll_variance(j) == pytest.approx(drop, abs=1.1e-3 if j <= 4 else 3e-4), j
    assert noll_variance(2) + noll_variance(3) == pytest.approx(2 * 0.449, rel=2e-3)
    # the fitting error beyond J modes: the table, then Noll's asymptote (continuous to 1.5 %)
    assert noll_residual(21) == NOLL_DELTA[-1]
    assert noll_residual(22) == pytest.approx(NOLL_DELTA[-1] * 22 ** -0.866 / 21 ** -0.866,
                                              rel=0.02)
    assert noll_residual(4000) == pytest.approx(0.2944 * 4000 ** (-np.sqrt(3) / 2))


def _layer(L0, direction=30.0):
    return Atmosphere(L0=L0, profile=Profile.single_layer(10.0, wind_direction=direction))


def test_kolmogorov_variance_by_integration_is_noll_closed_form():
    atm = _layer(np.inf)
    modes = (2, 4, 5, 7, 9, 11, 16)
    ma = ModalAtmosphere(modes=modes, atmosphere=atm, diameter=8.0)
    nm2 = (atm.wavelength / (2 * np.pi) * 1e9) ** 2 * (8.0 / atm.r0_los()) ** (5 / 3)
    want = np.array([noll_variance(j) for j in modes]) * nm2
    np.testing.assert_allclose(ma.variance(), want, rtol=3e-4)
    # a finite outer scale takes most from the low orders (tip-tilt keeps 0.14 at D/L0 = 0.32)
    finite = ModalAtmosphere(modes=modes, atmosphere=_layer(25.0), diameter=8.0).variance()
    kept = finite / want
    assert np.all(np.diff(kept) >= -1e-12) and kept[0] == pytest.approx(0.14, abs=0.01)


def test_temporal_psd_integrates_to_the_variance():
    ma = ModalAtmosphere(modes=(2, 3, 4, 5, 6, 9), atmosphere=_layer(25.0), diameter=8.0)
    f = np.concatenate([np.geomspace(1e-5, 1.0, 2000)[:-1], np.linspace(1.0, 2000.0, 100000)])
    # 0.2 %: the trapezoid on the kernel table and the continuation beyond q = 100
    np.testing.assert_allclose(np.trapezoid(ma.psd(f), f, axis=0), ma.variance(), rtol=2e-3)


def test_tip_tilt_agrees_with_the_tilt_model():
    # the independent tip-tilt computation (Z-tilt filter, its own kernel), unobstructed,
    # on the ESO 35-layer profile: alpha = 4 a / D. Both tables sample the single layers'
    # along-wind notches, differently, so the PSDs are compared in half-decade bands (the
    # tilt model's table is the coarser, 40 points a decade: 2.2 % at most)
    atm = Atmosphere()
    ma = ModalAtmosphere(modes=(2, 3), atmosphere=atm, diameter=38.5)
    tilt = AtmosphericTilt(atmosphere=atm, diameter=38.5, obstruction=0.0)
    k = (4 / 38.5 * 1e-9 * lq.disturbances.MAS_PER_RAD) ** 2
    np.testing.assert_allclose(ma.variance() * k, tilt.variance(), rtol=2e-3)
    for lo in (0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0):
        f = np.geomspace(lo, 3 * lo, 300)
        np.testing.assert_allclose(np.trapezoid(ma.psd(f), f, axis=0) * k,
                                   np.trapezoid(tilt.psd(f), f, axis=0), rtol=0.03)


@pytest.mark.parametrize("j", [2, 4, 6, 7, 11])
def test_conan_asymptotic_slopes(j):
    # Kolmogorov, one layer: f^(-17/3) at high frequency for every radial order; at low
    # frequency f^(-2/3) for tip-tilt and flat for the others (Conan et al. 1995). Slopes
    # over a decade (the Bessel ripple averages out): within 0.1 of the asymptote
    n, _ = noll_indices(j)
    ma = ModalAtmosphere(modes=(j,), atmosphere=_layer(np.inf, 0.0), diameter=8.0)
    v_over_d = 10.0 / 8.0

    def slope(q1, q2):
        f = np.geomspace(q1, q2, 200) * v_over_d
        band = np.log(np.trapezoid(ma.psd(f)[:, 0], f))
        f2 = f * 10
        return (np.log(np.trapezoid(ma.psd(f2)[:, 0], f2)) - band) / np.log(10) - 1

    assert slope(20.0, 40.0) == pytest.approx(-17 / 3, abs=0.1)
    assert slope(1e-3, 2e-3) == pytest.approx(-2 / 3 if n == 1 else 0.0, abs=0.1)


def test_pairs_are_isotropic_and_sampled_psd():
    # the sum of a cos/sin pair does not depend on the wind direction
    f = np.geomspace(0.05, 50.0, 20)
    a = ModalAtmosphere(modes=(5, 6), atmosphere=_layer(25.0, 0.0), diameter=8.0).psd(f)
    b = ModalAtmosphere(modes=(5, 6), atmosphere=_layer(25.0, 37.0), diameter=8.0).psd(f)
    np.testing.assert_allclose(a.sum(axis=1), b.sum(axis=1), rtol=1e-10)
    assert not np.allclose(a[:, 0], b[:, 0], rtol=1e-3)
    ma = ModalAtmosphere(modes=(4,), atmosphere=_layer(25.0), diameter=8.0)
    psd = ma.sampled_psd(fs=500.0, n_grid=4096)
    assert isinstance(psd, lq.Psd) and psd.values.shape == (2049, 1)
    # frame averaging only removes variance
    assert psd.variance()[0] < ma.variance()[0]


def test_modal_bad_input():
    with pytest.raises(lq.LqgDesignError, match="modes"):
        ModalAtmosphere(modes=(1, 2))
    with pytest.raises(lq.LqgDesignError, match="modes"):
        ModalAtmosphere(modes=())
    with pytest.raises(lq.LqgDesignError, match="diameter"):
        ModalAtmosphere(modes=(4,), diameter=0.0)
    with pytest.raises(lq.LqgDesignError, match="atmosphere"):
        ModalAtmosphere(modes=(4,), atmosphere="ESO")
    ma = ModalAtmosphere(modes=(4,), atmosphere=_layer(np.inf), diameter=8.0)
    with pytest.raises(lq.LqgDesignError, match="freqs"):
        ma.psd([0.0, 1.0])
    with pytest.raises(lq.LqgDesignError, match="L0"):
        ma.sampled_psd(fs=500.0)
    with pytest.raises(lq.LqgDesignError, match="j"):
        noll_variance(1)


def test_pyramid_noise_per_mode():
    p = lq.disturbances.PyramidNoise()
    var = p.modal_variance(13.25, [2, 3, 4, 7, 11, 16, 22, 29, 37])
    # tip-tilt exactly the tilt model's (alpha = 4 a / D), then (n + 1)^-2 up to the
    # modulation radius (n + 1 = 2 x 4 = 8: radial order 7, j = 29), then flat
    tip = p.variance(13.25) / lq.disturbances.MAS_PER_RAD**2 * (38.5 / 4) ** 2 * 1e18
    assert var[0] == pytest.approx(tip) and var[1] == var[0]
    np.testing.assert_allclose(var[2:7] / var[0], (2 / np.array([3, 4, 5, 6, 7])) ** 2)
    assert var[7] == pytest.approx(var[0] / 16) and var[8] == var[7]
    with pytest.raises(lq.LqgDesignError, match="modes"):
        p.modal_variance(13.25, [1])
    # a modulation under 1 lambda/D caps every mode at tip-tilt's noise, never above it
    small = lq.disturbances.PyramidNoise(modulation=0.5)
    low = small.modal_variance(13.25, [2, 4, 11])
    tip_small = small.variance(13.25) / lq.disturbances.MAS_PER_RAD**2 * (38.5 / 4) ** 2 * 1e18
    np.testing.assert_allclose(low, tip_small)
