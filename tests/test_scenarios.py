"""MICADO scenarios: components, exact PSDs, noise, reproducibility, bad input."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest

import lqgdesign as lq
from lqgdesign import scenarios
from lqgdesign.disturbances import PyramidNoise
from lqgdesign.errors import LqgDesignError


@pytest.fixture(scope="module")
def full():
    return scenarios.micado("atm+windshake+vibrations", magnitude=13.25, duration=10.0, seed=5)


def test_structure(full):
    assert full.d.shape == (5000, 2)
    assert full.loop == lq.Loop(500.0, 2) and full.fs == 500.0
    assert set(full.psds) == {"atm", "windshake", "vibrations"} == set(full.components)
    np.testing.assert_allclose(full.d, sum(full.components.values()), rtol=1e-12)
    np.testing.assert_allclose(full.noise_var, PyramidNoise().variance(13.25), rtol=1e-12)
    for p in full.psds.values():
        assert p.freqs[0] == 0 and p.freqs[-1] == 250.0 and p.n_modes == 2
    with pytest.raises(dataclasses.FrozenInstanceError):
        full.fs = 1000.0
    with pytest.raises(ValueError):
        full.d[0, 0] = 1.0                                  # read-only
    with pytest.raises(TypeError):
        full.psds["extra"] = full.psds["atm"]                # read-only mapping


def test_component_levels(full):
    var = {k: p.variance() for k, p in full.psds.items()}
    atm = np.sqrt(np.mean(var["atm"]))
    assert abs(atm - 9.6) < 0.05                            # design note, per axis
    # windshake scaled to 10 x atmospheric rms (continuous); frame averaging at 500 Hz
    # removes < 0.1% of either (all their power is below 30 Hz)
    np.testing.assert_allclose(np.sqrt(np.mean(var["windshake"])), 10 * atm, rtol=1e-3)
    np.testing.assert_allclose(np.sqrt(var["vibrations"]), 42.0, rtol=1e-3)
    np.testing.assert_allclose(full.total_psd().values, sum(p.values for p in full.psds.values()))


def test_cases_share_the_atmosphere_for_one_seed(full):
    atm_only = scenarios.micado("atm", seed=5)
    assert set(atm_only.psds) == {"atm"}
    np.testing.assert_array_equal(atm_only.d, full.components["atm"])
    other = scenarios.micado("atm", seed=6)
    assert not np.allclose(other.d, atm_only.d)
    ws = scenarios.micado("atm+windshake", seed=5)
    np.testing.assert_array_equal(ws.components["windshake"], full.components["windshake"])


def test_minimum_variance_runs_and_matches_the_vibration_model(full):
    bound = lq.minimum_variance(full.total_psd(), full.loop, full.noise_var)
    total = full.total_psd().variance()
    assert np.all(bound > 0) and np.all(bound < total)
    # the vibration component: cepstral bound from its table vs Riccati bound from its model
    mv_psd = lq.minimum_variance(full.psds["vibrations"], full.loop, full.noise_var)
    mv_model = lq.minimum_variance(full.models["vibrations"], full.loop, full.noise_var)
    np.testing.assert_allclose(mv_psd, mv_model, rtol=0.02)   # table resolution 0.008 Hz


def test_equivalent_layer_keeps_the_variance():
    one = scenarios.micado("atm", seed=1, equivalent_layer=True)
    many = scenarios.micado("atm", seed=1)
    np.testing.assert_allclose(one.psds["atm"].variance(), many.psds["atm"].variance(),
                               rtol=2e-3)
    assert not np.allclose(one.psds["atm"].values, many.psds["atm"].values, rtol=0.1)


def test_default_build_is_fast():
    scenarios.micado(seed=0)                                # warm the cached tilt kernel
    t0 = time.perf_counter()
    scenarios.micado(seed=1)
    assert time.perf_counter() - t0 < 2.0


def test_strehl():
    s = scenarios.micado("atm", duration=0.1, seed=0)
    lod = 2200e-9 / 38.5 * 180 / np.pi * 3600e3
    assert abs(lod - 11.8) < 0.05                           # design note
    np.testing.assert_allclose(s.tip_tilt_strehl([0.0, lod**2]), [1.0, 1 / (1 + np.pi**2 / 2)])


@pytest.mark.parametrize("kwargs, name", [
    ({"case": "atm+vibrations"}, "case"), ({"magnitude": 30.0}, "magnitude"),
    ({"magnitude": np.nan}, "magnitude"), ({"duration": 0.0}, "duration"),
    ({"duration": -1.0}, "duration"), ({"duration": 0.001}, "duration"),
    ({"seed": -3}, "seed"), ({"noise": PyramidNoise(fs=1000.0)}, "noise"),
])
def test_bad_input(kwargs, name):
    with pytest.raises(LqgDesignError, match=name):
        scenarios.micado(**kwargs)


def test_psd_figure_and_study(full, tmp_path):
    import importlib.util
    from pathlib import Path

    from matplotlib.figure import Figure

    from lqgdesign.report import cumulative_psds, micado_psd_figure, psd_comparison_figure

    curves = cumulative_psds(full.psds)
    assert list(curves) == ["atmospheric tilt", "+ windshake", "+ vibrations"]
    np.testing.assert_allclose(curves["+ vibrations"].values, full.total_psd().values)
    fig = micado_psd_figure(full)
    assert isinstance(fig, Figure) and len(fig.axes) == 2
    assert all(len(ax.get_lines()) == 3 for ax in fig.axes)
    with pytest.raises(LqgDesignError, match="curves"):
        psd_comparison_figure({})
    with pytest.raises(LqgDesignError, match="scenario"):
        micado_psd_figure(object())
    spec = importlib.util.spec_from_file_location(
        "micado_psd", Path(__file__).parents[1] / "studies" / "micado_psd.py")
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    out = tmp_path / "micado_psd.png"
    assert study.main(["--output", str(tmp_path)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["micado_psd.png"]  # no temporary left


def test_high_orders_with_astigmatism_vibrations():
    from lqgdesign.disturbances import Atmosphere, ModalAtmosphere, Vibration
    from lqgdesign.scenarios import micado_high_orders

    vibs = [Vibration(20.0, 0.002, 50.0, 30.0), Vibration(61.0, 0.002, 40.0, 20.0)]
    sc = micado_high_orders(modes=(4, 6, 5), duration=20.0, seed=4, astigmatism_vibrations=vibs)
    assert sc.case == "high-orders+vibrations" and sc.unit == "nm" and sc.modes == (4, 6, 5)
    assert sc.d.shape == (10_000, 3) and not sc.d.flags.writeable
    # atmosphere: the modal model's sampled PSD; noise: the pyramid's per-mode law
    atm = ModalAtmosphere(modes=(4, 6, 5), atmosphere=Atmosphere(zenith_angle=30.0))
    f = sc.psds["atm"].freqs
    np.testing.assert_allclose(sc.psds["atm"].values, atm.sampled_psd(
        fs=500.0, n_grid=2 * (f.size - 1)).values, rtol=1e-12)
    np.testing.assert_allclose(sc.noise_var, PyramidNoise().modal_variance(13.25, (4, 6, 5)))
    # vibrations on the astigmatisms only (rms_tip on mode 5, rms_tilt on mode 6), with
    # their analytic variance in the PSD and, to the scatter of 20 s of two narrow lines
    # (a few cycles of their 0.1 to 0.25 Hz correlation: 30 %), in the series
    vib = sc.components["vibrations"]
    assert np.all(vib[:, 0] == 0) and np.all(sc.psds["vibrations"].values[:, 0] == 0)
    want = np.array([30.0**2 + 20.0**2, 50.0**2 + 40.0**2])
    power = np.trapezoid(sc.psds["vibrations"].values[:, 1:], f, axis=0)
    np.testing.assert_allclose(power, want, rtol=0.02)
    np.testing.assert_allclose(vib[:, 1:].var(axis=0), want, rtol=0.3)
    # the same seed draws the same atmosphere with or without the vibrations
    plain = micado_high_orders(modes=(4, 6, 5), duration=20.0, seed=4)
    assert plain.case == "high-orders"
    np.testing.assert_array_equal(plain.d, sc.components["atm"])
    with pytest.raises(LqgDesignError, match="unit mas"):
        sc.tip_tilt_strehl(1.0)
    for kwargs, name in (({"modes": (3, 5)}, "modes"), ({"modes": (5, 5)}, "modes"),
                         ({"modes": (4, 5), "astigmatism_vibrations": vibs}, "astigmatism"),
                         ({"modes": (5, 6), "astigmatism_vibrations": [1.0]}, "vibrations"),
                         ({"modes": (5,), "duration": 0.001}, "duration")):
        with pytest.raises(LqgDesignError, match=name):
            micado_high_orders(**kwargs)
