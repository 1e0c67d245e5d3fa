"""The margins from one factorisation per mode (``_linalg.Response``) against the previous
route, which rebuilt the frequency response (balancing, eigendecomposition, Schur form) at
every root-finder evaluation, and the prepared response against a dense solve."""

import control
import numpy as np
import pytest

import lqgdesign as lq
from lqgdesign._linalg import Response, freqresp
from lqgdesign.analysis import _margins
from lqgdesign.controllers import hybrid
from lqgdesign.controllers._base import controller_matrices, is_decoupled, mode_matrices

FS = 500.0
V = lq.DisturbanceModel.vibration
FIELDS = ("gain_margin_upper", "gain_margin_lower", "phase_margin_deg", "crossover_hz",
          "delay_margin_s", "delay_margin_frames", "modulus_margin")


class _PerCall:
    """The previous route: every evaluation, on the grid or at one frequency, is a fresh
    :func:`freqresp` call (its own balancing, eigendecomposition and Schur form)."""

    def __init__(self, *mats):
        self.mats = mats

    def siso(self, z):
        return freqresp(*self.mats, z)[:, 0, 0]

    def at(self, z):
        return freqresp(*self.mats, np.atleast_1d(z))[0]


class _Counting(Response):
    """The real prepared response, counting its factorisations and evaluations."""

    built = 0
    points = 0

    def __init__(self, *mats):
        type(self).built += 1
        super().__init__(*mats)

    def at(self, z):
        type(self).points += 1
        return super().at(z)


def _lowpass_integrator(gain, pole):
    # g / (z - 1) * ((1 - a) / (z - a))^2: a Jordan block at a, so the eigenvectors are
    # (numerically) dependent and the Schur route is taken, with an integrator beside it
    a = pole
    A = np.array([[1.0, 0.0, 0.0], [1 - a, a, 0.0], [0.0, 1 - a, a]])
    return control.ss(A, [[gain], [0.0], [0.0]], [[0.0, 0.0, 1.0]], [[0.0]], 1 / FS)


def _controllers():
    loop = lq.Loop(FS, 2)
    one = V(2.0, 0.3, 10.0, fs=FS)
    two = one + V(45.0, 0.01, 2.0, fs=FS)
    many = two + V(118.0, 0.003, 1.5, fs=FS) + V(63.0, 0.02, 1.0, fs=FS) \
        + V(190.0, 0.005, 0.7, fs=FS)
    yield "lqg-1line", lq.lqg(one, loop, 1.0), loop
    yield "lqg-2lines", lq.lqg(two, loop, 0.5), loop
    yield "lqg-5lines", lq.lqg(many, loop, 0.2), loop
    yield "lqg-5lines-d3", lq.lqg(many, lq.Loop(FS, 3), 0.2), lq.Loop(FS, 3)
    yield "lqg-2modes-og", lq.lqg(lq.DisturbanceModel.stack([two, many]), loop, [1.0, 0.3]), \
        lq.Loop(FS, 2, og=[0.8, 1.3])
    yield "integrator", lq.integrator(0.5, fs=FS), loop
    yield "integrator-leak", lq.integrator([0.3, 0.7], fs=FS, leak=[0.99, 0.95]), \
        lq.Loop(FS, 1)
    yield "integrator-unstable", lq.integrator(1.2, fs=FS), loop
    yield "lowpass-integrator", _lowpass_integrator(0.3, 0.9), loop
    yield "hybrid", hybrid([lq.lqg(lq.DisturbanceModel.stack([two, one]), loop, [1.0, 1.0]),
                            lq.integrator([0.4, 0.35], fs=FS, leak=[0.99, 1.0])]), loop


CASES = list(_controllers())


@pytest.mark.parametrize("name,ctrl,loop", CASES, ids=[c[0] for c in CASES])
def test_margins_equal_the_previous_route(name, ctrl, loop):
    # Both routes solve the same crossing equations from the same grid, with evaluations of
    # L that differ by rounding (1e-14 relative, balanced Schur or modal form, either way);
    # brentq stops at 1e-12 fs and the bounded minimiser at 1e-10 fs in frequency, where the
    # modulus is stationary, so 1e-9 relative bounds the difference with room for the
    # crossings' conditioning.
    assert is_decoupled(ctrl)
    A, B, C, D = controller_matrices(ctrl, fs=FS)
    og = loop.og_vector(D.shape[0])
    got = lq.margins(ctrl, loop)
    for i, g in enumerate(got):
        sub = lq.Loop(FS, loop.delay, og[i])
        want = _margins._siso_margins(mode_matrices(A, B, C, D, i), sub, 20001,
                                      response=_PerCall)
        assert g.stable == want.stable
        for field in FIELDS:
            assert getattr(g, field) == pytest.approx(getattr(want, field), rel=1e-9,
                                                      abs=0.0, nan_ok=True), field


def test_integrator_gain_margin_is_the_closed_form():
    # u_k = u_{k-1} + g y_k with one frame of delay: L = k g z^-1 / (1 - z^-1), the
    # characteristic polynomial z - 1 + k g, whose root leaves the unit circle at -1 for
    # k = 2 / g; an independent check of the fast route's phase crossover (at Nyquist)
    for g in (0.1, 0.5, 0.9):
        m = lq.margins(lq.integrator(g, fs=FS), lq.Loop(FS, 1))[0]
        assert m.gain_margin_upper == pytest.approx(2 / g, rel=1e-10)


@pytest.mark.parametrize("name,ctrl,loop", CASES[:5], ids=[c[0] for c in CASES[:5]])
def test_one_factorisation_per_mode(name, ctrl, loop):
    _Counting.built = _Counting.points = 0
    A, B, C, D = controller_matrices(ctrl, fs=FS)
    for i in range(D.shape[0]):
        _margins._siso_margins(mode_matrices(A, B, C, D, i), lq.Loop(FS, loop.delay), 20001,
                               response=_Counting)
    assert _Counting.built == D.shape[0]
    assert _Counting.points > 10 * D.shape[0]      # the root finders did reuse it


@pytest.mark.parametrize("name,ctrl,loop", CASES, ids=[c[0] for c in CASES])
def test_prepared_response_against_a_dense_solve(name, ctrl, loop):
    # Independent route: LU solve of (z I - A) x = B per point on the unbalanced matrices.
    # Away from the poles (|z - lambda| >= 1e-3) the resolvent's condition number is at most
    # ~1e3 * ||A|| times the eigenvector conditioning for the modal route, so 1e-9 relative
    # to the largest response value is rounding.
    A, B, C, D = controller_matrices(ctrl, fs=FS)
    lam = np.linalg.eigvals(A)
    f = np.linspace(0.37, FS / 2 - 0.37, 157)
    z = np.exp(2j * np.pi * f / FS)
    z = z[np.min(np.abs(z[:, None] - lam[None, :]), axis=1) > 1e-3]
    want = np.array([C @ np.linalg.solve(zk * np.eye(A.shape[0]) - A, B) + D for zk in z])
    scale = np.max(np.abs(want))
    H = Response(A, B, C, D)
    np.testing.assert_allclose(H(z), want, rtol=0, atol=1e-9 * scale)
    np.testing.assert_array_equal(H(z), freqresp(A, B, C, D, z))
    for zk, w in zip(z[::10], want[::10], strict=True):
        np.testing.assert_allclose(H.at(zk), w, rtol=0, atol=1e-9 * scale)
    for i in range(D.shape[0]):
        Hi = Response(*mode_matrices(A, B, C, D, i))
        np.testing.assert_allclose(Hi.siso(z), want[:, i, i], rtol=0, atol=1e-9 * scale)


def test_both_routes_are_exercised():
    # the cases above cover the modal and the Schur route of the prepared response
    routes = set()
    for _, ctrl, _ in CASES:
        A, B, C, D = controller_matrices(ctrl, fs=FS)
        routes |= {Response(*mode_matrices(A, B, C, D, i)).modal for i in range(D.shape[0])}
    assert routes == {True, False}


def test_at_a_pole_is_not_finite():
    # an integrator evaluated at z = 1: the inf of the vectorised route, not an exception
    H = Response(*controller_matrices(_lowpass_integrator(0.3, 0.9)))
    with np.errstate(divide="ignore", invalid="ignore"):
        assert not np.isfinite(H.at(1.0)).all()


def test_margins_do_not_depend_on_the_realisation():
    # The margins are properties of the transfer function: equal, to rounding, on similar
    # realisations (T A T^-1, T B, C T^-1) whose rounding differs. On about 1 in 70 of them
    # Im L(fs/2), zero but for rounding, has one sign on the grid and the other at one
    # point, which once broke the crossing's bracket; each must still give the margins.
    # Tolerance: the transforms' condition numbers are below 1e3, so the responses agree to
    # ~1e-12 and the roots (brentq to 1e-12 fs) well within 1e-9.
    loop = lq.Loop(FS, 2)
    ctrl = lq.lqg(V(2.0, 0.4, 5.0, fs=FS) + V(45.0, 0.01, 2.0, fs=FS), loop, 0.3)
    A, B, C, D = mode_matrices(*controller_matrices(ctrl), 0)
    want = _margins._siso_margins((A, B, C, D), loop, 20001)
    rng = np.random.default_rng(0)
    for _ in range(200):
        T = np.eye(A.shape[0]) + 0.3 * rng.standard_normal(A.shape)
        assert np.linalg.cond(T) < 1e3
        Ti = np.linalg.inv(T)
        got = _margins._siso_margins((T @ A @ Ti, T @ B, C @ Ti, D), loop, 20001)
        for field in FIELDS:
            assert getattr(got, field) == pytest.approx(getattr(want, field), rel=1e-9,
                                                        abs=0.0, nan_ok=True), field
