"""OG estimation from closed-loop telemetry with a sine probe, and its Cramer-Rao bound."""

from __future__ import annotations

import control
import numpy as np
import pytest

import lqgdesign as lq
from lqgdesign.analysis import og_crb
from lqgdesign.identify import optical_gain

FS = 500.0
LOOP = lq.Loop(FS, delay=2)
V = lq.DisturbanceModel.vibration
MODEL = V(0.8, 0.5, 20.0, fs=FS) + V(25.0, 0.01, 3.0, fs=FS) + V(90.0, 0.005, 2.0, fs=FS)
NV = 0.5
N = 15_000
PROBE = lq.SineProbe(57.0, 0.3)


def record(ctrl, og, seed, probe=PROBE, n=N):
    gen = np.random.default_rng(seed)
    loop = LOOP.with_og(og)
    run = lq.simulate(ctrl, MODEL.simulate(n, seed=gen), loop, NV, seed=gen, probe=probe)
    return lq.Telemetry.from_simulation(run, loop)


def test_probe_is_added_to_the_commands_behind_the_controller():
    # a zero controller applies the probe alone: r_k = d_k - s_{k-1} and
    # y_k = og (d_{k-1} - s_{k-2}) + w_k at delay 2, on both simulator routes
    zero = control.ss([[0.0]], [[0.0]], [[0.0]], [[0.0]], 1 / FS)
    d = MODEL.simulate(2000, seed=1)[:, 0]
    s = PROBE.series(2000, fs=FS)[:, 0]
    w = np.random.default_rng(2).standard_normal(2000)
    for og in (1.3, np.full(2000, 1.3)):
        loop = LOOP.with_og(1.3)
        run = lq.simulate(zero, d, loop, noise=w, probe=PROBE,
                          og=None if np.isscalar(og) else og)
        np.testing.assert_allclose(run.command, s, atol=1e-12)
        np.testing.assert_allclose(run.residual[1:], d[1:] - s[:-1], atol=1e-12)
        np.testing.assert_allclose(run.measurement[2:], 1.3 * (d[1:-1] - s[:-2]) + w[2:],
                                   atol=1e-12)


@pytest.mark.parametrize("kind", ["lqg", "integrator"])
@pytest.mark.parametrize("og", [0.7, 1.4])
def test_estimate_is_unbiased_and_at_the_cramer_rao_bound(kind, og):
    ctrl = lq.lqg(MODEL, LOOP, NV, fudge=10.0) if kind == "lqg" else lq.integrator(0.3, fs=FS)
    crb = og_crb(ctrl, MODEL, LOOP.with_og(og), NV, PROBE, n_steps=N)[0]
    est = [optical_gain(record(ctrl, og, seed), PROBE) for seed in range(20)]
    og_hat = np.array([e.og[0] for e in est])
    spread = og_hat.std(ddof=1)
    # unbiased: the mean within 3 standard errors of the mean (about 1 % here)
    assert abs(og_hat.mean() - og) < 3 * spread / np.sqrt(og_hat.size)
    # efficient: the sample standard deviation of 20 estimates scatters by about 16 %
    # (1 / sqrt(2 x 19)) around the bound; 2 of those sigmas each side
    assert 0.65 < spread / crb < 1.35
    # the reported standard error estimates the bound from the data alone
    assert np.mean([e.std[0] for e in est]) == pytest.approx(crb, rel=0.1)


def test_correcting_og_est_restores_the_pol():
    # at a true og of 1.4 the POL reconstructed with og_est = 1 carries (og - 1)(d - u);
    # with the estimated og it is d plus noise / og again
    ctrl = lq.integrator(0.3, fs=FS)
    gen = np.random.default_rng(5)
    loop = LOOP.with_og(1.4)
    d = MODEL.simulate(N, seed=gen)
    run = lq.simulate(ctrl, d, loop, NV, seed=gen, probe=PROBE)
    tel = lq.Telemetry.from_simulation(run, loop)
    est = optical_gain(tel, PROBE)
    truth = d[1:N - 1]                         # pol row i estimates d_{i+1}
    naive = tel.pol() - truth
    fixed = lq.Telemetry(tel.measurements, tel.commands, FS, 2, og_est=est.og).pol() - truth
    assert np.sqrt(np.mean(fixed**2)) < 1.1 * np.sqrt(NV) / 1.4
    assert np.sqrt(np.mean(naive**2)) > 2 * np.sqrt(np.mean(fixed**2))


def test_two_modes():
    two = lq.DisturbanceModel.stack([MODEL, V(3.0, 0.3, 5.0, fs=FS)])
    ctrl = lq.integrator([0.3, 0.2], fs=FS)
    probe = lq.SineProbe(57.0, (0.3, 0.4), phase=(0.0, -np.pi / 2))
    gen = np.random.default_rng(9)
    loop = LOOP.with_og((0.8, 1.2))
    run = lq.simulate(ctrl, two.simulate(N, seed=gen), loop, NV, seed=gen, probe=probe)
    est = optical_gain(lq.Telemetry.from_simulation(run, loop), probe)
    crb = og_crb(ctrl, two, loop, NV, probe, n_steps=N)
    assert est.og.shape == est.std.shape == (2,)
    assert np.all(np.abs(est.og - [0.8, 1.2]) < 4 * crb)


@pytest.mark.parametrize(("make", "match"), [
    (lambda: lq.SineProbe(0.0, 1.0), "freq"),
    (lambda: lq.SineProbe(10.0, 0.0), "amplitude"),
    (lambda: lq.SineProbe(10.0, [1.0, np.nan]), "amplitude"),
    (lambda: lq.SineProbe(10.0, 1.0, phase=[[0.0]]), "phase"),
    (lambda: lq.SineProbe(300.0, 1.0).series(10, fs=FS), "freq"),
    (lambda: optical_gain(record(lq.integrator(0.3, fs=FS), 1.0, 0, n=150), PROBE), "periods"),
    (lambda: optical_gain(record(lq.integrator(0.3, fs=FS), 1.0, 0, n=2000), np.ones(3)),
     "SineProbe"),
    (lambda: optical_gain(np.ones((10, 1)), PROBE), "Telemetry"),
    (lambda: lq.simulate(lq.integrator(0.3, fs=FS), np.zeros(10), LOOP, probe=np.ones(9)),
     "probe"),
    (lambda: og_crb(control.ss(np.eye(2), [[0.3, 0.1], [0.1, 0.3]], np.eye(2),
                               [[0.3, 0.1], [0.1, 0.3]], 1 / FS),
                    lq.DisturbanceModel.stack([MODEL, MODEL]), LOOP, NV, PROBE, n_steps=N),
     "decoupled"),
    (lambda: og_crb(lq.integrator(1.5, fs=FS), MODEL, LOOP, NV, PROBE, n_steps=N), "unstable"),
    (lambda: optical_gain(record(lq.integrator(0.3, fs=FS), 1.0, 0, probe=None), PROBE), "line"),
    (lambda: optical_gain(record(lq.integrator(0.3, fs=FS), 1.0, 0),
                          lq.SineProbe(71.3, 0.3)), "line"),
    (lambda: og_crb(lq.integrator(0.3, fs=FS), MODEL, LOOP, NV, 57.0, n_steps=N), "SineProbe"),
])
def test_bad_input(make, match):
    with pytest.raises(lq.LqgDesignError, match=match):
        make()


@pytest.mark.parametrize("kind", ["lqg", "integrator"])
def test_design_probe_meets_the_precision_at_the_cost_it_states(kind):
    ctrl = lq.lqg(MODEL, LOOP, NV, fudge=10.0) if kind == "lqg" else lq.integrator(0.3, fs=FS)
    pd = lq.tune.design_probe(ctrl, MODEL, LOOP, NV, n_steps=N, precision=0.03)
    assert og_crb(ctrl, MODEL, LOOP, NV, pd.probe, n_steps=N)[0] == pytest.approx(0.03, rel=1e-9)
    # the designed probe delivers its precision: the spread of 20 estimates (16 % scatter of
    # a 20-sample standard deviation; 2 of those each side)
    est = [optical_gain(record(ctrl, 1.0, 50 + s, probe=pd.probe), pd.probe).og[0]
           for s in range(20)]
    assert 0.65 < np.std(est, ddof=1) / 0.03 < 1.35
    # the added variance by an independent route: the probe alone (no disturbance, no
    # noise) through the simulated loop, its mean square after the transient
    run = lq.simulate(ctrl, np.zeros(40_000), LOOP, probe=pd.probe)
    assert np.mean(run.residual[5000:] ** 2) == pytest.approx(pd.added_variance[0], rel=2e-3)
    base = lq.residual_variance(ctrl, MODEL, LOOP, NV)[0]
    assert pd.cost[0] == pytest.approx(pd.added_variance[0] / base, rel=1e-12)
    # the cheapest frequency stays off the vibration lines, where Phi_v peaks
    assert min(abs(pd.probe.freq - 25.0), abs(pd.probe.freq - 90.0)) > 2.0
    assert pd.candidate_added[np.argmin(np.abs(pd.freqs - 25.0))] > 10 * pd.candidate_added.min()


def test_design_probe_bad_input():
    ctrl = lq.integrator(0.3, fs=FS)
    with pytest.raises(lq.LqgDesignError, match="precision"):
        lq.tune.design_probe(ctrl, MODEL, LOOP, NV, n_steps=N, precision=1.5)
    with pytest.raises(lq.LqgDesignError, match="freqs"):
        lq.tune.design_probe(ctrl, MODEL, LOOP, NV, n_steps=N, precision=0.03, freqs=[300.0])
    with pytest.raises(lq.LqgDesignError, match="stable"):
        lq.tune.design_probe(lq.integrator(1.2, fs=FS), MODEL, LOOP, NV, n_steps=N,
                             precision=0.03)
    # 500 frames hold fewer than 20 periods of 5 Hz: not a candidate the estimator could use
    pd = lq.tune.design_probe(ctrl, MODEL, LOOP, NV, n_steps=500, precision=0.3,
                              freqs=[5.0, 57.0])
    assert pd.probe.freq == 57.0
    with pytest.raises(lq.LqgDesignError, match="periods"):
        lq.tune.design_probe(ctrl, MODEL, LOOP, NV, n_steps=500, precision=0.3, freqs=[5.0])


def _plain_telemetry(y, u):
    return lq.Telemetry(np.asarray(y, float), np.asarray(u, float), fs=FS, delay=2)


@pytest.mark.parametrize("commands", [np.zeros((N, 1)), np.full((N, 1), 2.5)])
def test_commands_without_the_probe_are_refused_as_such(commands):
    # issue 16 item 17: all-zero commands were reported as "x must not contain NaN" (their
    # PSD, 0 / 0); constant ones the same
    y = np.random.default_rng(0).standard_normal((N, 1))
    with pytest.raises(lq.LqgDesignError, match=r"commands of mode\(s\) \[0\] are constant .*"
                                                 r"carry no probe at 57 Hz"):
        optical_gain(_plain_telemetry(y, commands), PROBE)


def test_constant_measurements_and_mismatched_probes_are_refused():
    s = PROBE.series(N, fs=FS)
    with pytest.raises(lq.LqgDesignError, match=r"measurements of mode\(s\) \[1\] are constant"):
        optical_gain(_plain_telemetry(np.column_stack([np.roll(-s[:, 0], 2), np.zeros(N)]),
                                      np.hstack([s, s])), PROBE)
    with pytest.raises(lq.LqgDesignError, match="probe.amplitude .* 1 values"):
        optical_gain(_plain_telemetry(np.roll(-s, 2, axis=0), s), lq.SineProbe(57.0, (0.3, 0.2)))
    big = s.copy()
    big[100] = 1e200
    with pytest.raises(lq.LqgDesignError, match=r"commands must have samples of magnitude "
                                                 r"<= 1e\+100"):
        optical_gain(_plain_telemetry(np.roll(-s, 2, axis=0), big), PROBE)


def test_noise_free_probe_alone_gives_the_og_exactly():
    # y_k = -og s_{k-2} (the probe through the optical gain, no disturbance, no noise): the
    # estimate is og to rounding, with a zero-ish standard error
    s = PROBE.series(N, fs=FS)
    y = np.zeros_like(s)
    y[2:] = -1.3 * s[:-2]
    est = optical_gain(_plain_telemetry(y, s), PROBE)
    assert est.og[0] == pytest.approx(1.3, rel=1e-12)
    assert est.std[0] < 1e-12
