"""Loop transfer functions, evaluated from the state space (never from polynomials).

With ``z = exp(2 j pi f / fs)`` and the controller ``C(z)`` from ``y`` to ``u``:

* open loop        ``L(z) = og z^{-delay} C(z)``
* rejection        ``E(z) = (I + z^{-delay} C(z) og)^{-1}``   (``d`` to ``r``)
* noise transfer   ``N(z) = -z^{-1} E(z) C(z)``                (``w`` to ``r``)

Arrays are returned with shape (n_freqs,) for one mode and
(n_freqs, n_modes, n_modes) otherwise. The ``*_system`` functions return the
same transfer functions as ``control.StateSpace`` objects, with signals named in
the loop's vocabulary: ``d[i]`` (disturbance) and ``w[i]`` (measurement noise) in,
``r[i]`` (residual) out; for the open loop, broken at the measurement, ``y[i]`` in
and ``yc[i]`` out (the correction term ``og u_{k-delay}`` that the loop subtracts
from the measurement, so that closing it is ``y = og d_{k-delay+1} - yc + w``).
"""

from __future__ import annotations

import control
import numpy as np

from .. import _validate as v
from .._linalg import freqresp
from ..controllers._base import controller_matrices
from ..errors import LqgDesignError
from ..loop import Loop, require_loop
from ..models import Psd, require_disturbance
from ._closed_loop import closed_loop_matrices

__all__ = ["controller_response", "frequency_grid", "noise_system", "noise_transfer",
           "open_loop", "open_loop_system", "rejection", "rejection_system", "residual_psd"]


def frequency_grid(*, fs, n: int = 4096, fmin: float | None = None) -> np.ndarray:
    """A grid for Bode plots: ``n`` log-spaced points from ``fmin`` (default fs/1e5) to fs/2.

    Parameters
    ----------
    fs : float
        Loop rate in Hz (> 0).
    n : int
        Number of points (>= 2).
    fmin : float, optional
        Lowest frequency in Hz, in (0, fs/2).
    """
    fs = v.positive("fs", fs)
    fmin = fs * 1e-5 if fmin is None else v.positive("fmin", fmin)
    if fmin >= fs / 2:
        raise LqgDesignError(f"fmin must be < fs/2 = {fs / 2:g} Hz, got {fmin:g}")
    return np.geomspace(fmin, fs / 2, v.integer("n", n, minimum=2))


def controller_response(controller, freqs, *, fs=None) -> np.ndarray:
    """``C(z)`` at ``freqs`` (Hz), shape (n_freqs, n_modes, n_modes).

    Parameters
    ----------
    controller : control.StateSpace
        Discrete controller from ``y`` to ``u``.
    freqs : (n_freqs,) array
        Frequencies in Hz, in [0, fs/2].
    fs : float, optional
        Loop rate in Hz the controller's ``dt`` must match.
    """
    A, B, C, D = controller_matrices(controller, fs=fs)
    fs = 1.0 / controller.dt
    return freqresp(A, B, C, D, np.exp(2j * np.pi * v.frequencies(freqs, fs) / fs))


def open_loop(controller, loop: Loop, freqs) -> np.ndarray:
    """``L(f) = og z^{-delay} C(z)``.

    Parameters
    ----------
    controller : control.StateSpace
        Discrete controller from ``y`` to ``u`` at the loop rate.
    loop : Loop
        Rate, delay and true optical-gain mismatch.
    freqs : (n_freqs,) array
        Frequencies in Hz, in [0, fs/2].
    """
    Cz, zd, og = _pieces(controller, loop, freqs)
    return _squeeze(og[None, :, None] * zd[:, None, None] * Cz)


def rejection(controller, loop: Loop, freqs) -> np.ndarray:
    """``E(f) = (I + z^{-delay} C(z) og)^{-1}``, from ``d`` to ``r``.

    Evaluated on the closed loop's state space, so it stays finite at the
    controller's own poles (``E = 0`` at 0 Hz for an integrator).

    Parameters
    ----------
    controller : control.StateSpace
        Discrete controller from ``y`` to ``u`` at the loop rate.
    loop : Loop
        Rate, delay and true optical-gain mismatch.
    freqs : (n_freqs,) array
        Frequencies in Hz, in [0, fs/2].
    """
    return _squeeze(_closed_response(controller, loop, freqs, "d"))


def noise_transfer(controller, loop: Loop, freqs) -> np.ndarray:
    """``N(f) = -z^{-1} E(z) C(z)``, from the measurement noise ``w`` to ``r``.

    Parameters
    ----------
    controller : control.StateSpace
        Discrete controller from ``y`` to ``u`` at the loop rate.
    loop : Loop
        Rate, delay and true optical-gain mismatch.
    freqs : (n_freqs,) array
        Frequencies in Hz, in [0, fs/2].
    """
    return _squeeze(_closed_response(controller, loop, freqs, "w"))


def rejection_system(controller, loop: Loop) -> control.StateSpace:
    """``E`` as a ``control.StateSpace`` from ``d[i]`` to ``r[i]``.

    Parameters
    ----------
    controller : control.StateSpace
        Discrete controller from ``y`` to ``u`` at the loop rate.
    loop : Loop
        Rate, delay and true optical-gain mismatch.
    """
    return _ss(closed_loop_matrices(controller, loop).block("r", "d"), loop, "rejection",
               "d", "r")


def noise_system(controller, loop: Loop) -> control.StateSpace:
    """``N`` as a ``control.StateSpace`` from ``w[i]`` to ``r[i]``.

    Parameters
    ----------
    controller : control.StateSpace
        Discrete controller from ``y`` to ``u`` at the loop rate.
    loop : Loop
        Rate, delay and true optical-gain mismatch.
    """
    return _ss(closed_loop_matrices(controller, loop).block("r", "w"), loop, "noise_transfer",
               "w", "r")


def open_loop_system(controller, loop: Loop) -> control.StateSpace:
    """``L = og z^{-delay} C`` as a ``control.StateSpace`` from ``y[i]`` to ``yc[i]``.

    The controller, then the delay and the optical gain (module docstring for the names).

    Parameters
    ----------
    controller : control.StateSpace
        Discrete controller from ``y`` to ``u`` at the loop rate.
    loop : Loop
        Rate, delay and true optical-gain mismatch.
    """
    Ac, Bc, Cc, Dc = controller_matrices(controller, fs=loop.fs)
    n, m, dl = Ac.shape[0], Dc.shape[0], loop.delay
    N = n + dl * m
    A = np.zeros((N, N))
    A[:n, :n] = Ac
    A[n:n + m, :n] = Cc
    A[n + m:, n:N - m] = np.eye((dl - 1) * m)
    B = np.vstack([Bc, Dc, np.zeros(((dl - 1) * m, m))])
    C = np.zeros((m, N))
    C[:, N - m:] = np.diag(loop.og_vector(m))
    return _ss((A, B, C, np.zeros((m, m))), loop, "open_loop", "y", "yc")


def _pieces(controller, loop, freqs):
    require_loop(loop)
    f = v.frequencies(freqs, loop.fs)
    Cz = controller_response(controller, f, fs=loop.fs)
    zd = np.exp(-2j * np.pi * f * loop.delay / loop.fs)
    return Cz, zd, loop.og_vector(Cz.shape[1])


def _closed_response(controller, loop, freqs, inputs):
    require_loop(loop)
    f = v.frequencies(freqs, loop.fs)
    mats = closed_loop_matrices(controller, loop).block("r", inputs)
    return freqresp(*mats, np.exp(2j * np.pi * f / loop.fs))


def _squeeze(H):
    return H[:, 0, 0] if H.shape[1] == 1 and H.shape[2] == 1 else H


def _ss(mats, loop, name, inputs, outputs):
    m = mats[3].shape[0]
    return control.ss(*mats, 1.0 / loop.fs, name=name,
                      inputs=[f"{inputs}[{i}]" for i in range(m)],
                      outputs=[f"{outputs}[{i}]" for i in range(m)])


def residual_psd(controller, disturbance, loop: Loop, noise_var, *, freqs=None) -> np.ndarray:
    """One-sided PSD of ``r``, shape (n_freqs, n_modes), units^2/Hz.

    ``S_r,i = sum_j |E_ij|^2 S_d,j + sum_j |N_ij|^2 (2 noise_var_j / fs)``, with the
    disturbance modes taken as independent.

    Parameters
    ----------
    controller : control.StateSpace
        Discrete controller from ``y`` to ``u`` at the loop rate.
    disturbance : DisturbanceModel or Psd
        Evaluated at ``freqs`` for a model; a Psd is used on its own grid.
    loop : Loop
        Rate, delay and true optical-gain mismatch.
    noise_var : float or (n_modes,) array
        Variance of the measurement noise ``w`` (>= 0).
    freqs : (n_freqs,) array, optional
        Frequencies in Hz in [0, fs/2]; required for a model, None for a Psd.
    """
    cl = closed_loop_matrices(controller, loop)
    m = cl.n_modes
    return _output_psd(cl, cl.C[:m], cl.D[:m], disturbance, noise_var, freqs)


def _output_psd(cl, C, D, disturbance, noise_var, freqs) -> np.ndarray:
    """One-sided PSDs (n_freqs, n_out) of the outputs ``C X + D [d; w]`` of closed loop ``cl``."""
    m = cl.n_modes
    if isinstance(require_disturbance(disturbance), Psd):
        if freqs is not None:
            raise LqgDesignError("freqs must be None for a Psd (its own grid is used)")
        f, Sd = disturbance.freqs, disturbance.values
    else:
        if freqs is None:
            raise LqgDesignError("freqs (Hz, in [0, fs/2]) is required for a DisturbanceModel")
        f = v.frequencies(freqs, cl.fs)
        Sd = disturbance.psd(f)
    if disturbance.n_modes != m:
        raise LqgDesignError(f"controller has {m} channel(s), the disturbance "
                             f"{disturbance.n_modes}")
    nv = v.per_mode("noise_var", noise_var, m, allow_zero=True)
    # one evaluation from [d; w]: the disturbance in the first m input columns, noise in the last
    H = freqresp(cl.A, cl.B, C, D, np.exp(2j * np.pi * f / cl.fs))
    E, N = H[:, :, :m], H[:, :, m:]
    return (np.einsum("fij,fj->fi", np.abs(E) ** 2, Sd)
            + np.einsum("fij,j->fi", np.abs(N) ** 2, 2.0 * nv / cl.fs))
