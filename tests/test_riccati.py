"""The robust filtering Riccati solver.

A solution with a small relative residual whose predictor ``A - K C`` is stable
is *the* stabilising solution (it is unique), so residual plus stability is a
complete check, independent of how the solution was found.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

import lqgdesign as lq
from lqgdesign import riccati
from lqgdesign.riccati import _sda, riccati_residual, solve_filter_riccati

FS = 500.0


def _problem(model, r):
    A, B, C, D = model.A, model.B, model.C, model.D
    return A, C, B @ B.T, D @ D.T + r * np.eye(model.n_modes), B @ D.T


def windshake_like():
    """Huge dynamic range: a 400 mas windshake-like resonance next to sub-mas vibrations."""
    return (lq.DisturbanceModel.vibration(1.2, 0.3, 400.0, fs=FS)
            + lq.DisturbanceModel.vibration(200.0, 1e-3, 0.5, fs=FS)
            + lq.DisturbanceModel.vibration(60.0, 1e-4, 1.0, fs=FS))


def _check_stabilising(A, C, Q, R, S, sol):
    # residual plus a stable predictor identifies the unique stabilising solution, whatever
    # route produced it; 1e-12 is four decades above rounding on these 6-state problems
    assert sol.residual < 1e-12
    assert riccati_residual(A, C, Q, R, S, sol.P) < 1e-12
    assert np.max(np.abs(np.linalg.eigvals(A - sol.K @ C))) < 1


@pytest.mark.parametrize("fudge", [1e3, 1e4])
def test_hard_cases_give_the_stabilising_solution(fudge):
    # scipy fails on these on some processors and BLAS builds, not on others: the answer
    # must be right either way (benchmarks/bench_riccati.py reports which route ran)
    model = windshake_like()
    A, C, Q, R, S = _problem(model, fudge * 1e-4 * model.variance()[0])
    _check_stabilising(A, C, Q, R, S, solve_filter_riccati(A, C, Q, R, S))


@pytest.mark.parametrize("fudge", [1.0, 1e3, 1e4])
def test_fallback_solves_when_scipy_fails(monkeypatch, fudge):
    # make scipy fail on purpose, so the fallback is exercised on every machine
    def failing(*args, **kwargs):
        raise np.linalg.LinAlgError("scipy failure simulated by the test")

    monkeypatch.setattr(riccati.sla, "solve_discrete_are", failing)
    model = windshake_like()
    A, C, Q, R, S = _problem(model, fudge * 1e-4 * model.variance()[0])
    sol = solve_filter_riccati(A, C, Q, R, S)
    assert sol.method == "sda"
    _check_stabilising(A, C, Q, R, S, sol)


def test_a_poor_scipy_answer_is_not_accepted(monkeypatch):
    # scipy returning a wrong P (residual far above GOOD_RESIDUAL) must not be passed on
    true = sla.solve_discrete_are
    monkeypatch.setattr(riccati.sla, "solve_discrete_are",
                        lambda *a, **k: 1.5 * true(*a, **k))
    model = windshake_like()
    A, C, Q, R, S = _problem(model, 1e-4 * model.variance()[0])
    sol = solve_filter_riccati(A, C, Q, R, S)
    assert sol.method == "sda"
    _check_stabilising(A, C, Q, R, S, sol)


def test_sda_agrees_with_scipy_on_an_easy_case():
    model = lq.DisturbanceModel.vibration(20.0, 0.05, 3.0, fs=FS) + lq.DisturbanceModel.ar(
        [0.95], 1.0, fs=FS)
    A, C, Q, R, S = _problem(model, 0.5)
    P_scipy = sla.solve_discrete_are(A.T, C.T, Q, R, s=S)
    P_sda = _sda(A, C, Q, R, S)
    np.testing.assert_allclose(P_sda, P_scipy, rtol=1e-9, atol=1e-12 * np.abs(P_scipy).max())
    assert riccati_residual(A, C, Q, R, S, P_sda) < 1e-13


def test_residual_detects_a_wrong_solution():
    model = lq.DisturbanceModel.ar([0.9], 1.0, fs=FS)
    A, C, Q, R, S = _problem(model, 1.0)
    P = solve_filter_riccati(A, C, Q, R, S).P
    assert riccati_residual(A, C, Q, R, S, P) < 1e-14
    assert riccati_residual(A, C, Q, R, S, 1.01 * P) > 1e-3


def test_singular_measurement_noise_is_refused():
    model = lq.DisturbanceModel.ar([0.9], 1.0, fs=FS)
    A, C = model.A, model.C
    with pytest.raises(lq.RiccatiError, match="positive definite"):
        solve_filter_riccati(A, C, np.eye(1), np.zeros((1, 1)))


def test_no_stabilising_solution_raises():
    # an unobservable, undamped mode driven by noise: no stabilising solution exists
    A = np.diag([1.0, 0.5])
    C = np.array([[0.0, 1.0]])
    with pytest.raises(lq.RiccatiError, match="no stabilising"):
        solve_filter_riccati(A, C, np.eye(2), np.eye(1))


def _scipy_P(A, C, Q, R, S):
    return sla.solve_discrete_are(A.T, C.T, Q, R, s=S)


def _first_order_error(A, C, Q, R, S, P):
    """Norm of the Newton-Hewer correction at ``P``: the first-order distance from ``P`` to the
    exact solution (the residual mapped through the inverse of ``X -> X - Acl X Acl^T``)."""
    from lqgdesign._linalg import stein
    G = A @ P @ C.T + S
    K = np.linalg.solve((C @ P @ C.T + R).T, G.T).T
    res = A @ P @ A.T + Q - K @ G.T - P
    Acl = A - K @ C
    return np.linalg.norm(stein(Acl, (res + res.T) / 2))


def _design_equations():
    """Filter Riccati equations the designs solve, each (label, A, C, Q, R, S)."""
    out = []
    # the LQG filter of vibration models (controllers.lqg: Q = B B^T, R = D D^T + r, S = B D^T)
    vib = (lq.DisturbanceModel.vibration(20.0, 0.05, 3.0, fs=FS)
           + lq.DisturbanceModel.vibration(55.0, 2e-3, 1.0, fs=FS)
           + lq.DisturbanceModel.ar([0.95], 1.0, fs=FS))
    for fudge in (0.1, 1.0, 10.0):
        out.append((f"vibrations fudge {fudge:g}", *_problem(vib, fudge * 0.5)))
    out.append(("windshake-like, small noise",
                *_problem(windshake_like(), 1e-7 * windshake_like().variance()[0])))
    # near-marginal: a 60 Hz line of damping 1e-4 under heavy noise, the predictor's radius
    # within 1e-4 of 1 (its pole is at radius 1 - 7.5e-5)
    line = lq.DisturbanceModel.vibration(60.0, 1e-4, 1.0, fs=FS)
    out.append(("near-marginal line", *_problem(line, 1e6 * line.variance()[0])))
    # correlated noise, S = K Sp far from 0: the LQG of an innovation-form model (what the
    # subspace identification delivers) ...
    form = vib.innovation_form(0.5)
    A, C, K, Sp = form.A, form.C, form.K, form.innovation_cov
    model = lq.DisturbanceModel.from_innovation(form)
    out.append(("innovation-form model", *_problem(model, 0.5)))
    # ... and the noise removal's equation on it (identify: Q = K Sp K^T, R = Sp - nv,
    # S = K Sp), with nv 0.9 of the largest removable (then Q - S R^-1 S^T is indefinite)
    z = np.exp(1j * np.linspace(0, np.pi, 4001))
    phi = min(float(np.abs((C @ np.linalg.solve(zi * np.eye(A.shape[0]) - A, K))[0, 0]
                           + 1) ** 2 * Sp[0, 0]) for zi in z)
    out.append(("noise removal", A, C, K @ Sp @ K.T, Sp - 0.9 * phi * np.eye(1), K @ Sp))
    return out


@pytest.mark.parametrize("label, A, C, Q, R, S", _design_equations(),
                         ids=[e[0] for e in _design_equations()])
def test_sda_first_route_agrees_with_scipy(label, A, C, Q, R, S):
    # the SDA answer is taken first on these equations; scipy's QZ solver is an independent
    # route to the same unique stabilising solution
    sol = solve_filter_riccati(A, C, Q, R, S)
    assert sol.method == "sda"
    _check_stabilising(A, C, Q, R, S, sol)
    P_scipy = _scipy_P(A, C, Q, R, S)
    assert riccati_residual(A, C, Q, R, S, P_scipy) < 1e-12
    # two approximate solutions differ by at most the sum of their distances to the exact one;
    # each distance is estimated to first order by its Newton correction (the residual times
    # the conditioning of the equation, which grows as the predictor nears the unit circle);
    # a factor 10 covers the second-order terms, 1e-15 ||P|| the rounding of P itself
    bound = (_first_order_error(A, C, Q, R, S, sol.P)
             + _first_order_error(A, C, Q, R, S, P_scipy))
    assert np.linalg.norm(sol.P - P_scipy) <= 10 * bound + 1e-15 * np.linalg.norm(P_scipy)
    # and the gain the controller uses, relative to its largest entry: the worst seen here is
    # 5e-13 (the near-marginal line, whose conditioning is ~1/(1 - radius) = 1e4 times that of
    # the others); 1e-8 leaves four decades for other BLAS builds and is still far below any
    # change a design would notice
    K_scipy = np.linalg.solve((C @ P_scipy @ C.T + R).T, (A @ P_scipy @ C.T + S).T).T
    np.testing.assert_allclose(sol.K, K_scipy, rtol=0, atol=1e-8 * np.abs(K_scipy).max())


def test_fallback_to_scipy_when_sda_cannot_solve():
    # a scalar equation whose cross term makes Q - S R^-1 S^T = -1 (indefinite, as in the
    # noise removal's equations) and so the doubling's first W = 1 + G H exactly 0: SDA fails
    # outright, and scipy's solver must give the answer. The DARE reduces to
    # P^2 + (4a - a^2 - 2) P + 1 = 0: P = 4 (K = 0, A - K C = -0.5) or P = 1/4 (unstable)
    A, C, Q, R, S = (np.array([[x]]) for x in (-0.5, 1.0, 3.0, 1.0, 2.0))
    with pytest.raises(np.linalg.LinAlgError):
        _sda(A, C, Q, R, S)
    sol = solve_filter_riccati(A, C, Q, R, S)
    assert sol.method == "scipy"
    # the closed form to rounding (the quadratic's roots are well separated)
    np.testing.assert_allclose(sol.P, [[4.0]], rtol=1e-12)
    np.testing.assert_allclose(sol.K, [[0.0]], atol=1e-12)
    assert sol.residual <= riccati.GOOD_RESIDUAL
