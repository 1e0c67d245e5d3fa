"""Outlying samples (glitches) of a POL record: detection and repair.

Real-time-computer telemetry has glitches: a bad frame, a cosmic ray on the detector, a
lost frame filled with garbage (sometimes several in a row). One sample of 1e6 in a
record of unit noise raises every second moment the identification uses by 1e12 / n
and wrecks the design, so :func:`lqgdesign.tune.design` finds and repairs them first.

Detection
    Per mode, in two stages, each judging a statistic by its robust scale
    ``1.4826 median |.|`` (1.4826 makes the median absolute value the standard deviation
    of a Gaussian; the statistics have zero mean, so no centre is subtracted, which also
    keeps a line at the Nyquist rate, whose differences take two values, from a zero
    scale). A non-stationary record (a vibration that grows, a gust) would make its loud
    part look outlying against the whole record's scale, so the scale at a sample is the
    largest of the whole record's and of the same statistic over the block of
    :data:`OUTLIER_BLOCK` samples holding it and its two neighbouring blocks.

    1. Jumps. The first difference ``Delta_j = x_{j+1} - x_j`` is abnormal when
       ``|Delta_j| > threshold * scale_j``. A glitch is an excursion: an abnormal jump
       away from the signal followed, within :data:`OUTLIER_MAX_BURST` frames, by an
       abnormal jump back to within ``threshold * scale * L`` of the level it left
       (``L`` frames spanned); its samples are the outliers. An excursion at either end
       of the record needs no jump on its outer side. A jump that does not come back (a
       step, or a burst longer than :data:`OUTLIER_MAX_BURST` frames) cannot be told
       from the signal or repaired sensibly: the record is refused, naming the frame.
    2. Hidden glitches. Strong vibration lines dominate the first difference (a 200 Hz
       line of 24 mas rms gives it a scale of about 90 mas), and a glitch of a few
       hundred mas under them would pass the first stage yet raise the noise floor a
       hundredfold. With the first stage's outliers repaired, the AR model of the repair
       (below) predicts each sample from its ``p`` neighbours on either side; the
       interpolation residual ``x_t - x^_t = (1 / r_0) sum_{|k| <= p} r_|k| x_{t+k}``
       (``r_k = sum_i c_i c_{i+k}``) is abnormal when above ``threshold`` times its own
       scale (about 2 mas on the MICADO vibration case) and a glitch is the largest
       residual within ``p`` samples (its echoes at the neighbours are ``r_k / r_0`` of
       it). Repeated (at most three times) for glitches hiding one another.

    Outliers on more than :data:`OUTLIER_MAX_FRACTION` of a mode's frames are refused too
    (a record that glitchy is not one to design from), naming the first frames.

    The threshold :data:`OUTLIER_THRESHOLD` is 8 for both stages. On clean records both
    statistics stay below 6: over 432 MICADO mode records (every case, magnitudes 4 to
    17, with and without their noise, 10 and 60 s), 485 records of single damped lines
    (5 to 249 Hz, damping 1e-4 to 0.1, with and without noise) and pure lines up to the
    Nyquist rate, and 20 white records of 200 000 samples, the largest ratio was 4.9 for
    the first stage and 5.7 for the second (the interpolation residual of a line is
    nearly its innovation sequence, and that one held a 5.6 sigma sample). Both are
    near-Gaussian statistics: a Gaussian sample of a million exceeds 5.3 sigma about
    once, and 8 sigma has a probability of 1e-15 per sample. The margin up to 8 leaves
    room for heavier tails than Gaussian, and a glitch missed below it adds at most
    ``(8 scale)^2 / n`` to the record's variance.

Repair
    The outliers are replaced by least-squares AR interpolation: an AR model of order
    :data:`OUTLIER_AR_ORDER` is fitted to the record by forward-backward least squares
    on the prediction-error equations that involve no outlier, and the outlying values
    are the ones minimising the sum of the squared forward and backward prediction
    errors of the whole record (a linear least-squares problem in the missing values;
    A. J. E. M. Janssen, R. N. J. Veldhuis and L. B. Vries, IEEE Trans. Acoust. Speech
    Signal Process. 34 (1986) 317). That is the conditional mean of the missing
    samples under the model, so the repair does not bias the spectrum the
    identification sees, as a constant or a straight-line fill would at the
    vibration lines: only the missing samples' own unpredictable part (their share
    of the noise) is absent, a bias of at most :data:`OUTLIER_MAX_FRACTION` on the
    noise variance. The backward errors determine samples at the record's ends.
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.linalg as sla
from scipy import sparse
from scipy.sparse import linalg as splinalg

from .. import _validate as v
from .._linalg import lagged_gram
from ..errors import LqgDesignError, OutlierWarning

__all__ = ["OUTLIER_AR_ORDER", "OUTLIER_BLOCK", "OUTLIER_MAX_BURST", "OUTLIER_MAX_FRACTION",
           "OUTLIER_MIN_STEPS", "OUTLIER_THRESHOLD", "find_outliers", "repair_outliers",
           "repair_telemetry"]

#: abnormal frame-to-frame change, in robust sigmas of the first difference
OUTLIER_THRESHOLD = 8.0
#: longest run of consecutive bad frames repaired (frames)
OUTLIER_MAX_BURST = 10
#: largest fraction of a mode's frames that may be repaired
OUTLIER_MAX_FRACTION = 0.01
#: differences per block of the local scale
OUTLIER_BLOCK = 256
#: order of the AR model of the interpolation (fewer for short records: n_steps // 16)
OUTLIER_AR_ORDER = 32
#: shortest record accepted (samples)
OUTLIER_MIN_STEPS = 64
#: 1 / Phi^-1(3/4): the median absolute value of a Gaussian times this is its sigma
_MAD_TO_SIGMA = 1.482602218505602
#: frames named in a message
_SHOWN = 6
#: most windows of the record the interpolation's AR model is fitted on
_FIT_WINDOWS = 20_000
#: an interpolation residual below this fraction of the record's rms is rounding
_EXACT = 1e-9


def find_outliers(pol, *, threshold=OUTLIER_THRESHOLD) -> np.ndarray:
    """The outlying samples (glitches) of a record, per mode (see the module docstring).

    A difference ``Delta_j = x_{j+1} - x_j`` is abnormal when
    ``|Delta_j| > threshold * s_j``, ``s_j = 1.4826 max(median |Delta|, the same over
    the blocks of 256 differences at and around j)``; an outlier is a sample inside an
    abnormal jump away and an abnormal jump back (at most :data:`OUTLIER_MAX_BURST`
    frames apart), or between such a jump and the end of the record; then, the record
    repaired, a sample whose AR interpolation residual is abnormal by the same rule and
    the largest within the model's order.

    Parameters
    ----------
    pol : (n_steps,) or (n_steps, n_modes) array
        The record (POL measurements), finite, ``n_steps >= 64``.
    threshold : float
        Abnormal change in robust sigmas of the first difference (> 0; default
        :data:`OUTLIER_THRESHOLD`).

    Returns
    -------
    bool array, the shape of ``pol``
        True at the outlying samples.

    Raises
    ------
    LqgDesignError
        Bad input, or glitches that cannot be repaired: a jump that does not come back
        within :data:`OUTLIER_MAX_BURST` frames (a step, or a longer burst), or outliers
        on more than :data:`OUTLIER_MAX_FRACTION` of a mode's frames; the message names
        the frames.

    Examples
    --------
    >>> import numpy as np
    >>> from lqgdesign.identify import find_outliers
    >>> x = np.random.default_rng(0).standard_normal(1000)
    >>> x[[10, 500, 501]] = [40.0, -1e6, -1e6]
    >>> np.flatnonzero(find_outliers(x)).tolist()
    [10, 500, 501]
    """
    x = _record(pol)
    t = v.positive("threshold", threshold)
    return _find(x, t, "pol", 0).reshape(np.shape(pol))


def repair_outliers(pol, *, mask=None, threshold=OUTLIER_THRESHOLD) -> np.ndarray:
    """A copy of the record with its outliers replaced by least-squares AR interpolation.

    Per mode, with ``c = (1, -a_1, .., -a_p)`` the prediction-error filter of an AR(p)
    model fitted to the record (``p = min(32, n_steps // 16)``, forward-backward least
    squares on the equations free of outliers), the missing values ``z`` minimise

        sum_t (sum_i c_i x_{t-i})^2 + sum_t (sum_i c_i x_{t+i})^2

    over every t where the sums are defined, the known samples held fixed.

    Parameters
    ----------
    pol : (n_steps,) or (n_steps, n_modes) array
        The record, finite, ``n_steps >= 64``.
    mask : bool array of the shape of ``pol``, optional
        The samples to replace; default ``find_outliers(pol, threshold=threshold)``. At
        most :data:`OUTLIER_MAX_FRACTION` of each mode's samples.
    threshold : float
        Passed to :func:`find_outliers` when ``mask`` is None (> 0).

    Returns
    -------
    float array, the shape of ``pol``
        The record with the masked samples replaced (the others unchanged).

    Raises
    ------
    LqgDesignError
        What :func:`find_outliers` raises, or a mask of the wrong shape or type or
        covering too many samples.
    """
    x = _record(pol)
    if mask is None:
        bad = find_outliers(x, threshold=threshold)
    else:
        bad = np.asarray(mask)
        if bad.dtype != bool or bad.shape != np.shape(pol):
            raise LqgDesignError(
                f"mask must be a boolean array of the shape of pol {np.shape(pol)}, got "
                f"{bad.dtype} of shape {bad.shape}")
        bad = bad.reshape(x.shape)
        limit = _limit(x.shape[0])
        for i in range(x.shape[1]):
            if bad[:, i].sum() > limit:
                raise LqgDesignError(
                    f"mask must cover at most {OUTLIER_MAX_FRACTION:.0%} of a mode's samples "
                    f"({limit} of {x.shape[0]}), got {int(bad[:, i].sum())} in mode {i}")
    out = x.copy()
    for i in np.flatnonzero(bad.any(axis=0)):
        out[:, i] = _interpolate(x[:, i], bad[:, i])
    return out.reshape(np.shape(pol))


def repair_telemetry(telemetry, *, mask=None):
    """The telemetry with the glitches of its POL repaired, as :func:`lqgdesign.design` sees it.

    The POL ``p_k = y_k / og_est + u_{k-delay}`` is repaired as in ``design()``
    (:func:`find_outliers`, then :func:`repair_outliers`), and each repaired POL sample is
    written back into the measurement it came from, ``y_k = og_est (p_k - u_{k-delay})``, so
    that the returned record's :meth:`~lqgdesign.Telemetry.pol` is the repaired POL and
    every analysis of it (PSD, noise floor, replay) sees what the design saw. Commands are
    kept: a glitch in a recorded command shows up in the POL ``delay`` frames later, and is
    repaired there.

    Parameters
    ----------
    telemetry : Telemetry
        A closed-loop record.
    mask : bool array, optional
        The POL samples to repair, shaped like :meth:`~lqgdesign.Telemetry.pol` (e.g. a
        design's ``outliers``); default: found by :func:`find_outliers`, with the warning
        below (none when the mask is given).

    Returns
    -------
    (Telemetry, bool array)
        The repaired record (``telemetry`` itself when nothing was found) and the mask of
        the repaired POL rows, shaped like :meth:`~lqgdesign.Telemetry.pol`.

    Raises
    ------
    LqgDesignError
        Not a Telemetry, or glitches that cannot be repaired (as ``design()``).

    Warns
    -----
    OutlierWarning
        Once, counting the repaired samples and naming their telemetry frames.
    """
    from ..telemetry import Telemetry

    if not isinstance(telemetry, Telemetry):
        raise LqgDesignError(f"telemetry must be a lqgdesign.Telemetry, got "
                             f"{type(telemetry).__name__}")
    pol = telemetry.pol()
    data = v.series("telemetry POL", pol, min_length=OUTLIER_MIN_STEPS)
    if mask is None:
        fixed, mask = _repair_record(data, name="telemetry POL", offset=telemetry.delay,
                                     stacklevel=3)
    else:
        if np.shape(mask) not in (np.shape(pol), data.shape):
            raise LqgDesignError(f"mask must have the POL's shape {np.shape(pol)}, got "
                                 f"{np.shape(mask)}")
        mask = np.asarray(mask, dtype=bool).reshape(data.shape)
        fixed = repair_outliers(data, mask=mask) if mask.any() else data
    if not mask.any():
        return telemetry, mask.reshape(np.shape(pol))
    d = telemetry.delay
    y = np.array(telemetry.measurements, dtype=float).reshape(telemetry.n_steps, -1)
    u = np.asarray(telemetry.commands, dtype=float).reshape(telemetry.n_steps, -1)
    rows, cols = np.nonzero(mask)
    y[rows + d, cols] = telemetry.og_est[cols] * (fixed[rows, cols] - u[rows, cols])
    repaired = Telemetry(y.reshape(np.shape(telemetry.measurements)), telemetry.commands,
                         fs=telemetry.fs, delay=d, og_est=telemetry.og_est,
                         units=telemetry.units)
    return repaired, mask.reshape(np.shape(pol))


# ------------------------------------------------------------------ for design()
def _repair_record(data, *, name="pol", offset=0, stacklevel=3):
    """``(repaired, mask)``: ``data`` (2-D, finite) with its outliers repaired, warning once
    if there were any, and the mask of the repaired samples.

    ``offset`` is added to the row numbers named in the messages (a Telemetry's POL row
    ``i`` is its frame ``i + delay``). ``repaired`` is ``data`` itself when nothing was
    found.
    """
    bad = _find(data, OUTLIER_THRESHOLD, name, offset)
    if not bad.any():
        return data, bad
    fixed = repair_outliers(data, mask=bad)
    rows = np.flatnonzero(bad.any(axis=1)) + offset
    modes = np.flatnonzero(bad.any(axis=0))
    n = int(bad.sum())
    where = "" if data.shape[1] == 1 else f" in mode{'s' if modes.size > 1 else ''} " + \
        ", ".join(str(m) for m in modes)
    warnings.warn(
        f"{name}: {n} outlying sample{'s' if n > 1 else ''}{where} repaired by AR "
        f"interpolation (frame{'s' if rows.size > 1 else ''} {_list(rows)}; more than "
        f"{OUTLIER_THRESHOLD:g} robust sigmas of the frame-to-frame change from their "
        "neighbours, see lqgdesign.identify.find_outliers)",
        OutlierWarning, stacklevel=stacklevel)
    return fixed, bad


# ------------------------------------------------------------------ internals
def _record(pol) -> np.ndarray:
    x = v.series("pol", pol, min_length=OUTLIER_MIN_STEPS)
    if np.ndim(pol) > 2:
        raise LqgDesignError(f"pol must have shape (n_steps,) or (n_steps, n_modes), got "
                             f"{np.shape(pol)}")
    return x


def _limit(n: int) -> int:
    return max(1, int(OUTLIER_MAX_FRACTION * n))


def _list(frames) -> str:
    frames = [int(f) for f in frames]
    text = ", ".join(str(f) for f in frames[:_SHOWN])
    return text + (f" and {len(frames) - _SHOWN} more" if len(frames) > _SHOWN else "")


def _find(x: np.ndarray, t: float, name: str, offset: int) -> np.ndarray:
    """The outlier mask of the 2-D record ``x``; messages name ``name`` and frames + offset."""
    m = x.shape[1]
    return np.column_stack([_mode_outliers(x[:, i], t, name if m == 1 else f"{name} mode {i}",
                                           offset) for i in range(m)])


def _scale(dx: np.ndarray) -> np.ndarray:
    """Robust scale at each sample of ``dx``: the largest of the global one and the local
    ones of its block of OUTLIER_BLOCK samples (the remainder joins the last) and the two
    blocks beside it."""
    a = np.abs(dx)
    s = _MAD_TO_SIGMA * np.median(a)
    n_blocks = max(1, a.size // OUTLIER_BLOCK)
    cut = (n_blocks - 1) * OUTLIER_BLOCK
    local = _MAD_TO_SIGMA * np.concatenate(
        [np.median(a[:cut].reshape(n_blocks - 1, OUTLIER_BLOCK), axis=1), [np.median(a[cut:])]])
    padded = np.concatenate([[0.0], local, [0.0]])
    around = np.maximum(np.maximum(padded[:-2], padded[1:-1]), padded[2:])
    block = np.minimum(np.arange(a.size) // OUTLIER_BLOCK, n_blocks - 1)
    return np.maximum(around[block], s)


def _mode_outliers(x: np.ndarray, t: float, label: str, offset: int) -> np.ndarray:
    n = x.size
    bad = np.zeros(n, dtype=bool)
    with np.errstate(over="ignore", invalid="ignore"):
        dx = np.diff(x)
    scale = _scale(dx)
    if not np.all(scale > 0):
        # more than half the differences are exactly zero (a stuck or heavily quantised
        # sensor): no scale to judge a change by
        return bad
    with np.errstate(over="ignore", invalid="ignore"):
        jumps = np.flatnonzero(~(np.abs(dx) <= t * scale))
    lead = []                          # unresolved jumps near the start
    i = 0
    while i < jumps.size:
        j = int(jumps[i])
        base = x[j]
        end = None
        for k in jumps[i + 1:]:
            k = int(k)
            if k - j > OUTLIER_MAX_BURST:
                break
            with np.errstate(over="ignore", invalid="ignore"):
                back = abs(x[k + 1] - base) <= t * scale[j] * (k + 1 - j)
            if back:
                end = k
                break
        if end is not None:                               # an excursion j+1 .. end
            bad[j + 1:end + 1] = True
            i = int(np.searchsorted(jumps, end, side="right"))
            continue
        if n - 1 - j <= OUTLIER_MAX_BURST:                # bad samples to the end
            bad[j + 1:] = True
            break
        if j + 1 <= OUTLIER_MAX_BURST:                    # bad samples from the start
            lead.append(j)
            i += 1
            continue
        with np.errstate(over="ignore"):
            size = abs(float(dx[j]))
        raise LqgDesignError(
            f"{label} jumps at frame {j + 1 + offset} by {size:.3g} ({size / scale[j]:.3g} "
            f"robust sigmas of its frame-to-frame change) and does not come back within "
            f"{OUTLIER_MAX_BURST} frames: a step or a burst of more than {OUTLIER_MAX_BURST} "
            "bad frames, which cannot be repaired; cut the record before it or remove the jump")
    if lead:
        bad[:max(lead) + 1] = True
    if bad.sum() <= _limit(n):
        bad |= _hidden_outliers(x, bad, t)
    count, limit = int(bad.sum()), _limit(n)
    if count > limit:
        raise LqgDesignError(
            f"{label} has {count} outlying samples (frames "
            f"{_list(np.flatnonzero(bad) + offset)}), more than {OUTLIER_MAX_FRACTION:.0%} "
            f"of its {n} frames: too many glitches to repair; check the telemetry")
    return bad


def _hidden_outliers(x: np.ndarray, bad: np.ndarray, t: float) -> np.ndarray:
    """Isolated glitches too small for the first difference but not for the AR model.

    With the jumps' outliers repaired, each sample's interpolation residual from its
    ``p`` neighbours on either side, ``x_t - x^_t = (1 / r_0) sum_{|k| <= p} r_|k| x_{t+k}``
    (``r_k = sum_i c_i c_{i+k}``, ``c`` the AR filter), is judged by its own robust scale
    (global and local, as the first difference's); a glitch is the largest residual
    within ``p`` samples (its echoes at the neighbours are ``r_k / r_0`` of it).
    """
    n = x.size
    found = np.zeros(n, dtype=bool)
    for _ in range(3):                       # a glitch may hide another within p samples
        miss = bad | found
        y = _interpolate(x, miss) if miss.any() else x.astype(float)
        y = y - np.mean(y)
        c = _ar_filter(y, np.zeros(n, dtype=bool))
        p = c.size - 1
        r = np.correlate(c, c, mode="full")             # r_{-p} .. r_p
        res = np.correlate(y, r, mode="valid") / r[p]   # residual at t = p .. n-1-p
        scale = _scale(res)
        if not np.all(scale > _EXACT * np.sqrt(np.mean(y**2))):
            # predictable to rounding (a pure line): nothing to judge by
            return found
        big = np.abs(res) > t * scale
        peak = np.abs(res) >= _running_max(np.abs(res), p)
        new = np.flatnonzero(big & peak) + p
        new = new[~miss[new]]
        if new.size == 0:
            break
        found[new] = True
        if (bad | found).sum() > _limit(n):
            break
    return found


def _running_max(a: np.ndarray, half: int) -> np.ndarray:
    """max(a[j - half .. j + half]) at each j (the ends clipped)."""
    win = np.lib.stride_tricks.sliding_window_view(
        np.concatenate([np.full(half, -np.inf), a, np.full(half, -np.inf)]), 2 * half + 1)
    return win.max(axis=1)


def _ar_filter(y: np.ndarray, bad: np.ndarray) -> np.ndarray:
    """Prediction-error filter ``(1, -a_1, .., -a_p)`` of the AR model of the centred ``y``,
    fitted by forward-backward least squares on the windows free of ``bad`` samples."""
    p = max(1, min(OUTLIER_AR_ORDER, y.size // 16))
    # windows y_r .. y_{r+p} (evenly thinned to at most _FIT_WINDOWS: the coefficients
    # need no more), forward and backward equations
    n_win = y.size - p
    if n_win <= _FIT_WINDOWS and not bad.any():
        clean = np.arange(n_win)
        W = lagged_gram(y[:, None], p + 1)           # every window, without copying them
    else:
        clean = np.flatnonzero(~np.lib.stride_tricks.sliding_window_view(bad, p + 1)
                               .any(axis=1))
        clean = clean[np.linspace(0, clean.size - 1, min(clean.size, _FIT_WINDOWS)).astype(int)]
        W = None
    # forward equations: win[:, p] from win[:, p-1..0]; backward: win[:, 0] from win[:, 1..p]
    past = slice(p - 1, None, -1)
    # the normal equations when they are well conditioned (cond < 1e8: the coefficients
    # within ~1e-8 of least squares', five times faster, which counts over thousands of
    # modes), both directions' from the one Gram matrix of the windows; else least squares
    # by SVD
    if W is None:
        win = y[clean[:, None] + np.arange(p + 1)]
        W = win.T @ win
    gram = W[past, past] + W[1:, 1:]
    if np.linalg.cond(gram) < 1e8:
        coef = sla.solve(gram, W[past, p] + W[1:, 0], assume_a="pos", check_finite=False)
    else:
        win = y[clean[:, None] + np.arange(p + 1)]
        lhs = np.vstack([win[:, past], win[:, 1:]])
        rhs = np.concatenate([win[:, p], win[:, 0]])
        coef = sla.lstsq(lhs, rhs, cond=np.finfo(float).eps * max(lhs.shape),
                         lapack_driver="gelsd", check_finite=False)[0]
    return np.concatenate([[1.0], -coef])


def _interpolate(x: np.ndarray, bad: np.ndarray) -> np.ndarray:
    """``x`` with the samples at ``bad`` replaced by least-squares AR interpolation."""
    n = x.size
    mean = float(np.mean(x[~bad]))
    y = np.where(bad, 0.0, x - mean)
    c = _ar_filter(y, bad)
    p = c.size - 1
    # forward errors e_t = sum_i c_i y_{t-i} (t = p .. n-1) and backward errors
    # b_t = sum_i c_i y_{t+i} (t = 0 .. n-1-p) holding a missing sample: e = e0 + M z
    miss = np.flatnonzero(bad)
    shift = np.arange(p + 1)
    fwd = np.unique((miss[:, None] + shift).ravel())
    fwd = fwd[(fwd >= p) & (fwd < n)]
    bwd = np.unique((miss[:, None] - shift).ravel())
    bwd = bwd[(bwd >= 0) & (bwd <= n - 1 - p)]
    e0 = np.concatenate([y[fwd[:, None] - shift] @ c, y[bwd[:, None] + shift] @ c])
    # M is sparse (2 (p + 1) entries per column): the normal equations, banded
    rows, cols, vals = [], [], []
    k = np.broadcast_to(np.arange(miss.size)[:, None], (miss.size, p + 1))
    coef = np.broadcast_to(c, (miss.size, p + 1))
    t = miss[:, None] + shift                                      # forward rows of each z
    ok = (t >= p) & (t < n)
    rows.append(np.searchsorted(fwd, t[ok]))
    cols.append(k[ok])
    vals.append(coef[ok])
    t = miss[:, None] - shift                                      # backward rows
    ok = (t >= 0) & (t <= n - 1 - p)
    rows.append(fwd.size + np.searchsorted(bwd, t[ok]))
    cols.append(k[ok])
    vals.append(coef[ok])
    M = sparse.csr_array((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(e0.size, miss.size))
    z = np.atleast_1d(splinalg.spsolve((M.T @ M).tocsc(), -(M.T @ e0)))
    out = x.astype(float, copy=True)
    out[miss] = z + mean
    return out
