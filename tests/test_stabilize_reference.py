"""The stability refit's ADMM (``identify.stable_least_squares``) against an interior-point
solver, Clarabel through cvxpy, on the program of the module docstring stated afresh:

    minimise    ||X V blockdiag(Lambda_s, B) V^{-1} - Y||_F^2
    subject to  [[r I, B], [B^T, r I]] >= 0

on random problems and on the shift-invariance equations of real subspace fits that need
the refit. The ADMM's answer is read back from the ``A`` it returns (``B`` is the unstable
block of ``V^{-1} A V``)."""

import warnings

import numpy as np
import pytest
import scipy.linalg as sla

import lqgdesign as lq
from lqgdesign.identify._stabilize import stable_least_squares
from lqgdesign.identify._subspace import _check, _projection

cp = pytest.importorskip("cvxpy")
R = 0.9999
FS = 500.0
V = lq.DisturbanceModel.vibration
#: Clarabel's gap and feasibility tolerances, tightest first: the tightest it reports
#: "optimal" at is used (its interior-point iterates stall near 1e-10 on some problems)
CLARABEL_TOLS = (1e-10, 1e-9, 1e-8)


def _program(X, Y, A_raw, r):
    """The modal split of the docstring: ``A_raw = V w V^{-1}``, the modes of modulus >= r."""
    lam, vec = np.linalg.eig(A_raw)
    w, Vm = sla.cdf2rdf(lam, vec)
    return w, Vm, np.linalg.inv(Vm), np.flatnonzero(np.abs(lam) >= r)


def _clarabel(X, Y, A_raw, r):
    """``(B, objective, mu, tol)`` by Clarabel: the objective relative to ``||Y||_F^2``, ``mu``
    its smallest curvature in ``B`` (``sigma_min(X V_u)^2 sigma_min(V^-1_u)^2``), and the
    tolerance it met."""
    w, Vm, Vi, u = _program(X, Y, A_raw, r)
    k, s = u.size, np.linalg.norm(Y)
    ws = w.copy()
    ws[np.ix_(u, u)] = 0.0
    base = (X @ Vm @ ws @ Vi - Y) / s
    XV, Vu = X @ Vm[:, u] / s, Vi[u]
    B = cp.Variable((k, k))
    lmi = cp.bmat([[r * np.eye(k), B], [B.T, r * np.eye(k)]])
    prob = cp.Problem(cp.Minimize(cp.sum_squares(base + XV @ B @ Vu)), [(lmi + lmi.T) / 2 >> 0])
    for tol in CLARABEL_TOLS:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)     # cvxpy's "may be inaccurate"
            prob.solve(solver=cp.CLARABEL, tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=tol,
                       max_iter=500)
        if prob.status == "optimal":
            break
    assert prob.status == "optimal", prob.status
    mu = (np.linalg.svd(XV, compute_uv=False)[-1] * np.linalg.svd(Vu, compute_uv=False)[-1]) ** 2
    return B.value, float(prob.value), float(mu), tol, (w, Vm, Vi, u, base, XV, Vu)


def _check_against_clarabel(X, Y, A_raw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", lq.LqgDesignWarning)
        A, corr = stable_least_squares(X, Y, A_raw=A_raw, max_radius=R)
    assert corr.corrected
    # the ADMM's point was kept (not the radial shrinking it falls back to)
    assert corr.status.startswith("admm"), corr.status
    B_ref, f_ref, mu, tol, (w, Vm, Vi, u, base, XV, Vu) = _clarabel(X, Y, A_raw, R)
    B = (Vi @ A @ Vm)[np.ix_(u, u)]
    f = float(np.sum((base + XV @ B @ Vu) ** 2))
    # feasible: the block's 2-norm, hence the spectral radius, at most r (to rounding)
    assert np.linalg.norm(B, 2) <= R * (1 + 1e-12)
    assert corr.rho <= R * (1 + 1e-9)
    # Objective: Clarabel stops at a primal-dual gap of tol (absolute and relative), so the
    # optimum is at least f_ref - tol (1 + f_ref), and no feasible point is below it; the
    # ADMM stops at relative primal and dual residuals of 1e-8, whose objective excess is of
    # that order: it must be within 1e-7 of f_ref above, and cannot be below the optimum.
    gap = tol * (1 + f_ref)
    assert f >= f_ref - 10 * gap
    assert f <= f_ref * (1 + 1e-7) + gap
    # Minimiser: the objective is strongly convex with curvature mu, and at the constrained
    # optimum B* the first-order term is >= 0 on the feasible set, so every feasible B has
    # mu ||B - B*||_F^2 <= f(B) - f(B*); the difference of the two minimisers is bounded by
    # the sum of both points' distances (Clarabel's point feasible to tol).
    excess = max(f - f_ref, 0.0) + 10 * gap
    bound = 2 * np.sqrt(excess / mu) + 1e-8 * np.linalg.norm(B_ref)
    assert np.linalg.norm(B - B_ref) <= bound
    return f, f_ref, corr


def _random_problem(seed):
    # X A ~ Y with an A whose spectrum straddles the unit circle, 1 to 8 modes outside r
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 17))
    rows = 3 * n + int(rng.integers(0, 30))
    pairs = n // 2
    lam = rng.uniform(0.5, 1.05, pairs) * np.exp(1j * rng.uniform(0.05, 3.0, pairs))
    blocks = [np.array([[z.real, z.imag], [-z.imag, z.real]]) for z in lam]
    if n % 2:
        blocks.append(np.array([[rng.uniform(0.95, 1.05)]]))
    T = rng.standard_normal((n, n))
    A_true = T @ sla.block_diag(*blocks) @ np.linalg.inv(T)
    X = rng.standard_normal((rows, n))
    Y = X @ A_true + 0.05 * rng.standard_normal((rows, n))
    return X, Y, np.linalg.lstsq(X, Y, rcond=None)[0]


RANDOM = [s for s in range(40)
          if np.max(np.abs(np.linalg.eigvals(_random_problem(s)[2]))) >= R][:12]


@pytest.mark.parametrize("seed", RANDOM)
def test_admm_is_the_convex_optimum_on_random_problems(seed):
    _check_against_clarabel(*_random_problem(seed))


#: (disturbance, seed, order) of 2500-sample subspace fits whose least-squares A is unstable
_LINES = {"sharp": V(2.0, 0.5, 10.0, fs=FS) + V(45.0, 0.002, 2.0, fs=FS)
          + V(118.0, 0.001, 1.0, fs=FS),
          "lines": V(18.0, 0.005, 3.0, fs=FS) + V(63.0, 0.003, 1.0, fs=FS)
          + V(190.0, 0.0005, 0.5, fs=FS)}
FITS = [("sharp", 0, 10), ("sharp", 1, 24), ("sharp", 2, 12), ("lines", 0, 28),
        ("lines", 2, 16)]


@pytest.mark.parametrize("name,seed,order", FITS)
def test_admm_is_the_convex_optimum_on_subspace_fits(name, seed, order):
    gen = np.random.default_rng(seed)
    pol = _LINES[name].simulate(2500, seed=gen)[:, 0] + 0.3 * gen.standard_normal(2500)
    # the shift-invariance equations Gamma_up A = Gamma_down of subspace(pol, order)
    y, _, i = _check(pol, FS, None, order, "cva")
    _, U, s, Lf = _projection(y, i, "cva")
    gamma = U[:, :order] * np.sqrt(s[:order])
    gamma = Lf @ gamma if Lf is not None else gamma
    up, down = gamma[:-1], gamma[1:]
    A_raw = np.linalg.lstsq(up, down, rcond=None)[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", lq.LqgDesignWarning)
        res = lq.identify.subspace(pol, order, fs=FS)
    # the same equations as the fit's: its unconstrained A, which needed the refit
    np.testing.assert_allclose(res.A_raw, A_raw, rtol=0, atol=1e-10 * np.abs(A_raw).max())
    assert res.correction.corrected
    _check_against_clarabel(up, down, A_raw)


@pytest.mark.xfail(strict=True, reason="the ADMM's stopping test does not trigger on this "
                   "ill-conditioned program (curvature 1e-5): it runs its 5000 iterations, "
                   "though its point is the optimum (the test above)")
def test_admm_stops_by_its_tolerance_on_an_ill_conditioned_program():
    X, Y, A_raw = _random_problem(15)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", lq.LqgDesignWarning)
        _, corr = stable_least_squares(X, Y, A_raw=A_raw, max_radius=R)
    assert corr.status.startswith("admm converged"), corr.status
