"""Fast simulation of a discrete LTI system without a Python step per sample (private).

``x_{k+1} = A x_k + B u_k``, ``y_k = C x_k + D u_k`` is run block by block: with
block length L, the state at block starts follows ``x_{(b+1)L} = A^L x_{bL} + Gamma u_b``
(one small matrix product per block), and every output in a block is
``y_b = O x_{bL} + T u_b`` with the extended observability matrix ``O`` and the
lower block-Toeplitz matrix ``T`` of Markov parameters. The whole output is
then two large matrix products, which BLAS runs near peak speed. The result is
the same recursion, reorganised: it agrees with a per-sample loop to rounding.
"""

from __future__ import annotations

import numpy as np


def lsim(A, B, C, D, u, x0=None, block: int | None = None) -> np.ndarray:
    """Outputs of the system for inputs ``u`` of shape (n_steps, m); returns (n_steps, p)."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (A, B, C, D))
    u = np.asarray(u, dtype=float)
    n_steps, m = u.shape
    n, p = A.shape[0], C.shape[0]
    x = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float)
    if n == 0:
        return u @ D.T
    L = block or int(min(max(16, 4 * n), 128, max(n_steps, 1)))
    nb = -(-n_steps // L)
    ub = np.zeros((nb * L, m))
    ub[:n_steps] = u
    ub = ub.reshape(nb, L * m)

    # powers[i] = A^i, i = 0..L
    powers = np.empty((L + 1, n, n))
    powers[0] = np.eye(n)
    for i in range(1, L + 1):
        powers[i] = powers[i - 1] @ A
    CA = C @ powers[:L]                     # (L, p, n): C A^i
    obs = CA.reshape(L * p, n)
    markov = np.concatenate([D[None], CA[:L - 1] @ B], axis=0)   # h_0 = D, h_i = C A^{i-1} B
    T = np.zeros((L, p, L, m))
    for i in range(L):
        T[i, :, : i + 1, :] = markov[i::-1].transpose(1, 0, 2)
    T = T.reshape(L * p, L * m)
    Gamma = (powers[L - 1::-1] @ B).transpose(1, 0, 2).reshape(n, L * m)  # [A^{L-1}B .. B]
    AL = powers[L]

    drive = ub @ Gamma.T                    # (nb, n)
    X = np.empty((nb, n))
    for b in range(nb):
        X[b] = x
        x = AL @ x + drive[b]
    y = X @ obs.T + ub @ T.T                  # (nb, L p)
    return y.reshape(nb * L, p)[:n_steps]
