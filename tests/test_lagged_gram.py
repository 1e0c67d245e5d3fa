"""The Gram matrix of a block Hankel matrix without the matrix (``_linalg.lagged_gram``),
against the product of the Hankel matrix itself."""

import numpy as np
import pytest

from lqgdesign._linalg import lagged_gram


@pytest.mark.parametrize(("m", "n_lags"), [(1, 2), (1, 33), (1, 200), (2, 7), (3, 40)])
def test_lagged_gram_is_the_hankel_product(m, n_lags):
    gen = np.random.default_rng(n_lags)
    # a coloured record with a large offset: the recursion's rounding is relative to the
    # largest entries, and an offset makes the Gram's entries far larger than their spread
    y = np.cumsum(gen.standard_normal((3000, m)), axis=0) * 0.1 + 5.0
    j = y.shape[0] - n_lags + 1
    H = np.hstack([y[s:s + j] for s in range(n_lags)])       # row t: [y_t, .., y_{t+L-1}]
    G = lagged_gram(y, n_lags)
    # rounding of sums of j products, relative to the largest entry
    np.testing.assert_allclose(G, H.T @ H, rtol=0, atol=1e-12 * np.max(np.abs(H.T @ H)))
    np.testing.assert_array_equal(G, G.T)
