"""One-call data-driven LQG design: order, horizon and fudge search scored on held-out data.

Pipeline
    0. Glitches (a bad frame, a cosmic ray, a lost frame filled with garbage) are found
       by :func:`lqgdesign.identify.find_outliers` (an abnormal frame-to-frame change,
       more than 8 robust sigmas of the first difference, and back) and replaced by
       least-squares AR interpolation (:func:`lqgdesign.identify.repair_outliers`), with
       one :class:`lqgdesign.OutlierWarning` that counts them and names the frames; a
       record whose glitches cannot be repaired (a step, a burst longer than
       :data:`lqgdesign.identify.OUTLIER_MAX_BURST` frames, more than 1 % of the frames)
       is refused, naming the frames. A record without outliers is used as it is.
    1. ``pol`` (POL measurement ``p = d + n``, or a Telemetry that reconstructs it)
       is split in time: the first ``1 - holdout`` trains, the rest is
       held out. The noise variance, if not given, is estimated from the whole
       record with :func:`lqgdesign.identify.noise_variance`.
    2. For each candidate order (and, for subspace, horizon) a model of ``p`` is
       identified on the training part (:func:`lqgdesign.identify.subspace` or
       :func:`lqgdesign.identify.ar`),
       the noise is removed (:func:`lqgdesign.identify.remove_noise`; if
       the model cannot hold that much white noise, the largest admissible
       part is removed), and for each fudge factor the LQG controller
       :func:`lqgdesign.lqg` is built.
    3. Each controller is scored on data it was not fitted on, by replaying the
       record through its closed loop (:func:`lqgdesign.analysis.replay_variance`):
       the POL drives the loop as its disturbance, the mean square residual is
       taken over the held-out part (the training part warms the loop up), and
       the POL's white noise is corrected for exactly (its H2 contributions
       through the rejection and the noise transfer). A time-domain average has
       no frequency-resolution limit, so narrow vibration lines are scored as
       they are (a Welch PSD of a few thousand samples blurs them and mis-ranks
       the fudges). The score of a candidate is the sum over the modes.
    4. Coarse to fine. For subspace, the horizon (block rows of past and future)
       is chosen first at the coarse order nearest :data:`PILOT_ORDER` states per
       mode, among the
       default ``3 x order`` and the times :data:`HORIZON_TIMES` (slow lines
       need a past longer than ``3 x order`` samples). Then a geometric set of
       orders (2 to 64 states, more for several modes; with the default set the
       scan stops after ``PATIENCE`` orders in a row that did not improve) at
       that horizon, times half-decade fudges from 0.1 to 1e4 (each model's grid
       walked downhill to a grid minimum from the point nearest the best fudge so
       far, the score being unimodal in ``log(fudge)``: 3 or 4 of the 11); then
       the orders between the best one's neighbours, the horizons a factor
       ``sqrt(2)`` around the best one at the best order, and a bounded Brent search
       of ``log10(fudge)`` around the best fudge. The subspace projection of a
       horizon is computed once for all the orders fitted at it. With
       ``refine=True`` the best model is refined by
       :func:`lqgdesign.identify.refine` (prediction error ``delay`` steps ahead,
       the LQG's horizon) and kept if it scores better.
    5. Warm start (``previous=``: an earlier :class:`Design`, or the order, horizon and
       fudge of a controller file's header). Stage 4 is replaced by a search of the
       previous design's neighbourhood, whose models are first compared by a screen:
       the held-out ``delay``-step prediction error of the POL model
       (:func:`lqgdesign.identify.prediction_error` from the end of the training part),
       which is the loop's residual of an ideal predictive controller plus the noise, and
       needs neither the noise removal nor a controller. Orders are compared with a
       preference for the smaller model (the one-standard-error rule of cross-validation:
       L. Breiman et al., *Classification and Regression Trees*, 1984, sec. 3.4.3): the
       order preferred among those screened is the lowest whose screen is within one
       standard error of the lowest screen (the error of the difference of the two mean
       squared errors, from :data:`WARM_SE_BATCHES` batch means of the per-frame
       difference), so that a walk does not stop on a larger model that is better by noise
       only. Screened: the previous order and its two neighbours
       (:func:`_neighbour_orders`, about a factor 1.25 each side) at the previous horizon
       (the lower neighbour first: when it is preferred to the previous order the upper one
       is not fitted); when the preferred order is at an end of those, one step further
       that way, or, when that end is better than its neighbour by more than a standard
       error, a jump of :data:`WARM_MAX_STEPS` neighbour spacings, the orders between
       screened only if the jump's order is not preferred; for subspace, the horizon
       :data:`WARM_HORIZON_FACTOR` times longer at the preferred order, kept when its
       screen is lower (a previous horizon chosen on a record where a slow line mattered
       less can be too short; its projection keeps only that order's leading singular
       vectors). The chosen model alone is denoised and scored (the next best screened when
       it cannot be), at the previous fudge; then the fudge: the held-out score ``J`` at
       ``x = log10(fudge)`` is unimodal and smooth near its minimum, so the parabola
       through ``J(c - d), J(c), J(c + d)`` (``c`` the previous fudge, ``d =``
       :data:`WARM_FUDGE_STEP`) gives its vertex
       ``x* = c - d (J(c + d) - J(c - d)) / (2 (J(c + d) - 2 J(c) + J(c - d)))``, kept
       within :data:`WARM_FUDGE_SPAN` decades of ``c`` and scored when the parabola
       predicts it :data:`WARM_FUDGE_GAIN` below the best of the three (the end of the
       span on the lower side when the three points hold no minimum): two or three
       replays instead of a Brent search's six or more. No horizon pilot, no coarse grid. If no
       candidate of the neighbourhood can be built, the full search of stage 4 is run
       instead (and the progress messages say so).

The chosen candidate's model is the one fitted on the training part: its score
is an honest held-out estimate of the selection criterion (slightly
optimistic, since the same held-out data choose among the candidates).
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import control
import numpy as np
import scipy.optimize as so

from .. import _validate as v
from ..analysis import og_bound, replay_variance
from ..controllers import lqg
from ..errors import LqgDesignError, RiccatiError
from ..identify import ar, default_horizon, noise_variance, remove_noise
from ..identify import refine as refine_model
from ..identify._denoise import _remove_noise
from ..identify._diagnostics import prediction_errors
from ..identify._outliers import _repair_record
from ..identify._predictor import predictor_form
from ..identify._stabilize import MAX_RADIUS
from ..identify._subspace import _check as _subspace_check
from ..identify._subspace import _innovation_model as _subspace_model
from ..identify._subspace import _predictor as _subspace_predictor
from ..identify._subspace import _projection as _subspace_projection
from ..loop import Loop
from ..models import DisturbanceModel
from ..telemetry import Telemetry
from ._robust import check_og_range, margin_range, robust_lqg, stable_og_range

__all__ = ["CANDIDATE_DTYPE", "COARSE_FUDGES", "COARSE_ORDERS", "DESIGN_HOLDOUT",
           "DESIGN_METHODS", "DESIGN_MIN_STEPS", "HORIZON_TIMES", "PILOT_ORDER",
           "ROBUST_SCORE_POINTS", "WARM_EXCLUDE_MARGIN", "WARM_FUDGE_GAIN", "WARM_FUDGE_SPAN",
           "WARM_FUDGE_STEP", "WARM_HORIZON_FACTOR",
           "WARM_MAX_STEPS", "WARM_SE_BATCHES", "Design", "design",
           "previous_from_header"]

#: default coarse orders (states for one mode)
COARSE_ORDERS = (2, 4, 6, 8, 12, 16, 24, 32, 48, 64)
#: default coarse fudge factors: half decades from 0.1 to 1e4
COARSE_FUDGES = tuple(float(f) for f in np.logspace(-1, 4, 11))
#: default held-out fraction of the record
DESIGN_HOLDOUT = 0.3
#: shortest record accepted (samples): enough for a held-out Welch PSD and a small model
DESIGN_MIN_STEPS = 1024
#: shortest held-out and training parts (samples)
MIN_PART = 256
#: with the default orders, the coarse scan stops after this many orders in a row
#: (each 1.3 to 2 times the previous) that do not improve the best score
PATIENCE = 2
#: Brent tolerance on log10(fudge) in the fine search
FUDGE_XTOL = 0.02
#: subspace horizons tried besides the default, as times in seconds (horizon = time * fs)
HORIZON_TIMES = (0.05, 0.1, 0.2, 0.4)
#: og values (log-spaced over og_range, ends included) of the held-out robust score
ROBUST_SCORE_POINTS = 21
#: states per mode at which the subspace horizon is chosen (the coarse order nearest to it)
PILOT_ORDER = 24
#: warm start: the fudge search stays within this many decades of the previous fudge
WARM_FUDGE_SPAN = 0.3
#: warm start: the fudge's parabola is fitted through points this many decades apart
WARM_FUDGE_STEP = 0.15
#: warm start: the parabola's vertex is scored only when the parabola predicts it this
#: fraction below the best of its three points
WARM_FUDGE_GAIN = 1e-4
#: warm start: the longer horizon tried at the best order, times the previous one
WARM_HORIZON_FACTOR = math.sqrt(2)
#: warm start: neighbour spacings of the jump beyond the previous order's neighbours when
#: the order at an end of them is significantly better than the next (the orders between
#: screened only when the jump's is not preferred); one spacing when only preferred
WARM_MAX_STEPS = 2
#: warm start: the noise removal skips every scale above the admissible scale of a refined
#: point of its spectrum grid by more than rounding (remove_noise's own margin is 1e-3): such
#: a scale is not admissible (the disturbance spectrum is negative at that point), though
#: the Riccati solver may accept it to its residual tolerance, or fail slowly near the bound
#: (a failing solve costs several successful ones)
WARM_EXCLUDE_MARGIN = 1e-9
#: warm start: neighbouring orders are about this factor apart (at least one state)
WARM_ORDER_FACTOR = 1.25
#: warm start: batches of the held-out frames whose means give a screen's standard error
WARM_SE_BATCHES = 20

#: dtype of :attr:`Design.candidates`
CANDIDATE_DTYPE = np.dtype([("order", "i8"), ("horizon", "i8"), ("n_states", "i8"),
                            ("fudge", "f8"),
                            ("score", "f8"), ("fit_time", "f8"), ("stage", "U8"),
                            ("noise_removed", "f8"), ("prediction_error", "f8")])

#: identification methods :func:`design` can use
DESIGN_METHODS = ("subspace", "ar")


@dataclass(frozen=True, eq=False)
class Design:
    """Result of :func:`design`.

    Attributes
    ----------
    controller : control.StateSpace
        From ``y`` to ``u`` (as :func:`lqgdesign.lqg` returns).
    model : DisturbanceModel
        Model of the disturbance ``d`` the controller is built on.
    pol_model : DisturbanceModel
        Model of the POL measurement it was obtained from.
    order : int
        The identification order of the chosen candidate: states for
        ``"subspace"``, AR lags per mode for ``"ar"`` (``model.n_states`` counts states).
    horizon : int
        The subspace horizon (block rows of past and future) of the chosen
        candidate; 0 for ``"ar"``.
    fudge : float
        The chosen fudge factor.
    noise_var : (n_modes,) array
        Noise variance used for scoring (given or estimated).
    filter_noise_var : (n_modes,) array
        Noise variance the filter was built with (``noise_var``, or less when the
        model could not hold that much noise).
    predicted_variance : (n_modes,) array
        Held-out residual variance of the chosen candidate (the replay estimate
        of the module docstring).
    loop : Loop
        The loop designed for.
    candidates : structured array
        Every candidate (dtype :data:`CANDIDATE_DTYPE`): order, horizon (0 for
        AR), n_states, fudge, score (summed over modes), fit time of the model
        (s), stage ("horizon", "coarse", "fine", "brent", "refined"; "warm" for the
        neighbourhood of a warm start, ``previous=``), the fraction of ``noise_var``
        removed from the model, and the held-out ``delay``-step prediction error of the
        POL model summed over modes (the warm start's screen: NaN where not computed).
        A warm start's screened model that was not scored has a row of NaN fudge, score
        and noise fraction.
    method : str
        Identification method.
    refined : bool
        True if the chosen model came out of prediction-error refinement.
    time : float
        Seconds the design took.
    og_range : (float, float) or None
        The interval of true optical-gain mismatch the controller was made robust
        for (``design(..., og_range=...)``), None for the nominal design.
    og_model : float
        The optical-gain mismatch the filter assumes (the start of the robust tuning).
    worst_ratio : float
        Robust design: the largest ratio of the held-out residual variance (replay
        score at each og) to the og-aware bound of the identified model, over
        ``og_range``; NaN for the nominal design.
    stable_range : (float, float)
        Interval of true og keeping the loop stable (the margins at og = 1; computed on
        first access, which the design itself does not need). A
        controller coupling modes has no per-loop margins: NaN for a nominal design,
        and ``og_range`` itself (checked stable on a fine grid) for a robust one.
    outliers : (n_steps, n_modes) bool array or None
        The POL samples repaired before the design (step 0 of the module docstring):
        True where a glitch was replaced; all False for a clean record.
    """

    controller: control.StateSpace
    model: DisturbanceModel
    pol_model: DisturbanceModel
    order: int
    horizon: int
    fudge: float
    noise_var: np.ndarray
    filter_noise_var: np.ndarray
    predicted_variance: np.ndarray
    loop: Loop
    candidates: np.ndarray
    method: str
    refined: bool
    time: float
    og_range: tuple[float, float] | None = None
    og_model: float = 1.0
    worst_ratio: float = float("nan")
    outliers: np.ndarray | None = None
    # stable_range once known (not an argument: dataclasses.replace of the controller must
    # not carry an interval over)
    _stable: tuple[float, float] | None = dataclasses.field(default=None, init=False,
                                                            repr=False)

    @property
    def stable_range(self) -> tuple[float, float]:
        """The interval of true og keeping the loop stable (see the class docstring),
        computed on first access."""
        if self._stable is None:
            lo, hi = (margin_range(self.controller, self.loop) if self.og_range is None
                      else stable_og_range(self.controller, self.loop, *self.og_range))
            # a cache on a frozen instance: the value only depends on its fields
            object.__setattr__(self, "_stable", (float(lo), float(hi)))
        return self._stable

    def summary(self) -> str:
        """A short human-readable account of the design and the best candidates."""
        c = self.candidates
        finite = c[np.isfinite(c["score"])]
        best = finite[np.argsort(finite["score"])][:5]
        lines = [
            f"LQG design ({self.method}{', refined' if self.refined else ''}): "
            f"order {self.order} ({self.model.n_states} states"
            + (f", horizon {self.horizon}" if self.horizon else "")
            + f"), fudge {self.fudge:.4g}",
            f"  loop: fs {self.loop.fs:g} Hz, delay {self.loop.delay}",
        ]
        if self.outliers is not None and self.outliers.any():
            lines.append(f"  {int(self.outliers.sum())} outlying POL sample(s) repaired "
                         "before the design")
        lines += [
            "  noise variance: " + ", ".join(f"{x:.4g}" for x in self.noise_var)
            + " (filter: " + ", ".join(f"{x:.4g}" for x in self.filter_noise_var) + ")",
            "  predicted residual variance (held out): "
            + ", ".join(f"{x:.4g}" for x in self.predicted_variance)
            + " (rms " + ", ".join(f"{math.sqrt(x):.4g}" for x in self.predicted_variance) + ")",
            f"  stable for og in ({self.stable_range[0]:.4g}, {self.stable_range[1]:.4g})"
            + ("" if self.og_range is None else
               f"; robust over og in ({self.og_range[0]:g}, {self.og_range[1]:g}), worst "
               f"held-out ratio to the og-aware bound {self.worst_ratio:.4g}, assumed og "
               f"{self.og_model:.4g}"),
            f"  {c.size} candidates ({c.size - finite.size} failed) in {self.time:.1f} s; best:",
            "    order  horizon  states     fudge        score   stage",
        ]
        for row in best:
            lines.append(f"    {row['order']:5d}  {row['horizon']:7d}  {row['n_states']:6d}  "
                         f"{row['fudge']:8.3g}  {row['score']:11.5g}   {row['stage']}")
        return "\n".join(lines)


def design(pol, *, fs=None, delay=None, noise_var=None, orders=None, fudges=None,
           method: str = "subspace", refine: bool = False, holdout: float = DESIGN_HOLDOUT,
           progress=None, fine: bool = True, og_range=None, previous=None) -> Design:
    """Data-driven LQG design in one call (see the module docstring for the pipeline).

    Parameters
    ----------
    pol : (n_steps,) or (n_steps, n_modes) array, or Telemetry
        POL measurement sequence (``n_steps >= 1024``), or a
        :class:`lqgdesign.telemetry.Telemetry` (its ``.pol()``, ``.fs`` and
        ``.delay`` are used).
    fs : float
        Frame rate in Hz (> 0; required for an array, must match a Telemetry's).
    delay : int
        Loop delay in frames (>= 1; default 2, or the Telemetry's).
    noise_var : float or (n_modes,) array, optional
        Measurement noise variance (> 0); None estimates it with
        :func:`lqgdesign.identify.noise_variance`.
    orders : sequence of int, optional
        The coarse orders (>= 1; the identification ``order`` argument: states for
        ``"subspace"``, AR lags per mode for ``"ar"``). Default
        :data:`COARSE_ORDERS` (times the number of modes for a joint subspace model).
    fudges : sequence of float, optional
        The coarse fudge factors (> 0; default :data:`COARSE_FUDGES`).
    method : str
        ``"subspace"`` or ``"ar"``.
    refine : bool
        Refine the best model by prediction-error minimisation.
    holdout : float
        Fraction of the record held out for scoring, in [0.1, 0.9].
    progress : None, bool or callable
        True prints progress lines; a callable receives each message string.
    fine : bool
        Run the fine stages (orders between the best one's neighbours, Brent
        search of the fudge).
    og_range : (float, float), optional
        Make the controller robust over this interval of true optical-gain
        mismatch, ``0 < lo < hi``: the model chosen by the search is handed to
        :func:`lqgdesign.tune.robust_lqg` (fudge, assumed og and a min-max over the
        Kalman gain), and the result is scored on the held-out data at each og.
    previous : Design or mapping, optional
        Warm start (step 5 of the module docstring): an earlier :class:`Design` of the
        same ``method`` and number of modes (typically from an earlier record of the same
        loop), or a mapping with the keys ``"order"`` (int >= 1), ``"fudge"`` (> 0) and
        optionally ``"horizon"`` (int >= 0; 0 or None for the default horizon, ignored by
        ``"ar"``), as a controller file's header gives them (``ORDERi``, ``HORIZi``,
        ``FUDGEi``). Only the neighbourhood of that order, horizon and fudge is searched;
        ``orders``, ``fudges`` and ``fine`` then serve only the full search
        that is run if no candidate of the neighbourhood can be built.

    Returns
    -------
    Design
        No step draws random numbers: the same input gives the same design.

    Raises
    ------
    LqgDesignError
        Too short, NaN/inf or constant data, glitches that cannot be repaired (step
        0 of the module docstring), ``fs <= 0``, ``delay < 1``,
        ``noise_var <= 0``, orders < 1, fudges <= 0, an unknown method,
        ``holdout`` outside [0.1, 0.9], or no candidate that could be built; a
        ``previous`` that is neither a Design nor a mapping, a Design of another method
        or number of modes, a mapping without ``order`` or ``fudge`` or with other keys,
        an order < 1, a horizon < 0 or a fudge <= 0.

    Warns
    -----
    OutlierWarning
        Outlying samples were repaired (how many, and the first frames: rows of an
        array ``pol``, frames of a Telemetry).

    Examples
    --------
    A vibration at 30 Hz under white noise, designed from 8000 POL samples
    with a small search (the default search is wider):

    >>> import numpy as np
    >>> import lqgdesign as lq
    >>> fs = 500.0
    >>> true = lq.DisturbanceModel.vibration(30.0, 0.01, 5.0, fs=fs)
    >>> rng = np.random.default_rng(0)
    >>> pol = true.simulate(8000, seed=rng)[:, 0] + rng.standard_normal(8000)
    >>> des = lq.design(pol, fs=fs, delay=2, noise_var=1.0, orders=(2, 4), fine=False)
    >>> loop = lq.Loop(fs, delay=2)
    >>> ratio = (lq.residual_variance(des.controller, true, loop, 1.0)
    ...          / lq.minimum_variance(true, loop, 1.0))[0]
    >>> bool(ratio < 1.05)
    True
    """
    t_start = time.perf_counter()
    data, fs, delay, mask = _input(pol, fs, delay)
    des = _design(data, fs=fs, delay=delay, noise_var=noise_var, orders=orders,
                  fudges=fudges, method=method, refine=refine, holdout=holdout,
                  progress=progress, fine=fine, og_range=og_range, previous=previous,
                  t_start=t_start)
    return dataclasses.replace(des, outliers=mask)


def _design(data, *, fs, delay, noise_var, orders, fudges, method, refine, holdout, progress,
            fine, og_range, t_start, previous=None) -> Design:
    """:func:`design` on the checked, repaired and centred 2-D POL ``data``."""
    m = data.shape[1]
    if method not in DESIGN_METHODS:
        raise LqgDesignError(f"method must be one of {DESIGN_METHODS}, got {method!r}")
    frac = v.positive("holdout", holdout)
    if not 0.1 <= frac <= 0.9:
        raise LqgDesignError(f"holdout must be in [0.1, 0.9], got {frac!r}")
    say = _progress(progress)
    if og_range is not None:
        og_range = check_og_range(og_range)
    loop = Loop(fs, delay)
    coarse_orders = _orders(orders, m, method)
    coarse_fudges = _fudges(fudges)
    warm = _previous(previous, method, m)

    nv = _noise_var(data, fs, noise_var)

    n_val = int(round(frac * data.shape[0]))
    n_train = data.shape[0] - n_val
    if min(n_train, n_val) < MIN_PART:
        raise LqgDesignError(
            f"pol must leave at least {MIN_PART} samples for training and for the held-out "
            f"part (holdout), got {n_train} and {n_val}")

    search = _Search(data, n_train, fs, loop, nv, method, say)
    if warm is not None and not _warm_search(search, *warm):
        say("warm: no candidate near the previous design could be built "
            f"(last error: {search.last_error}); falling back to the full search")
        warm = None
    if warm is None:
        _full_search(search, coarse_orders, coarse_fudges, orders is None, fine, m)

    if refine:
        search.refine_best(delay)
        say(f"refinement: best {search.best_text()}")

    b = search.best
    controller, fudge, variance = b.controller, b.fudge, b.variance
    og_model, worst = 1.0, float("nan")
    if og_range is not None:
        rob = robust_lqg(b.model_d, loop, b.noise_used, og_range)
        controller, fudge, og_model = rob.controller, rob.fudge, rob.og_model
        ogs = np.geomspace(*og_range, ROBUST_SCORE_POINTS)
        held = np.array([replay_variance(controller, data, loop.with_og(float(g)), nv,
                                         start=n_train) for g in ogs])
        worst = float(np.max(held / og_bound(b.model_d, loop, nv, ogs)))
        variance = replay_variance(controller, data, loop, nv, start=n_train)
        say(f"robust over og in {og_range}: worst held-out ratio {worst:.4g}")
    say(f"done in {time.perf_counter() - t_start:.1f} s")
    table = np.array(search.rows, dtype=CANDIDATE_DTYPE)
    table.setflags(write=False)
    for arr in (nv, b.noise_used, variance):
        arr.setflags(write=False)
    # Design.stable_range computes the margins (or the robust check) when first read
    return Design(controller, b.model_d, b.model_p, b.order, b.horizon, fudge, nv,
                  b.noise_used, variance, loop, table, method, b.refined,
                  time.perf_counter() - t_start, og_range, og_model, worst)


def _full_search(search, coarse_orders, coarse_fudges, default_orders, fine, m):
    """Stage 4 of the module docstring: pilot horizons, coarse orders, fine stages."""
    method, say = search.method, search.say
    horizon, pilot = None, 0
    if method == "subspace":
        # the horizon the slow lines need, chosen once at a mid order
        pilot = min(coarse_orders, key=lambda o: abs(math.log(o / (PILOT_ORDER * m))))
        for h in search.horizons(pilot):
            search.evaluate(pilot, h, coarse_fudges, "horizon")
        if search.best is not None:
            horizon = search.best.horizon
            say(f"horizon: {horizon} (at order {pilot}), best so far {search.best_text()}")
    n_coarse = len(coarse_orders)
    worse = 0
    for i, order in enumerate(coarse_orders):
        before = search.best
        # each order at the chosen horizon and at its own default (small orders want
        # a short past); the same model when the two coincide
        for h in sorted({search.horizon(order, horizon), search.horizon(order, None)}):
            search.evaluate(order, h, coarse_fudges, "coarse")
        say(f"coarse {i + 1}/{n_coarse}: order {order}, best so far {search.best_text()}")
        # default grid: stop climbing once PATIENCE orders in a row above the pilot
        # order did not improve
        stalled = before is not None and search.best is before and order > pilot
        worse = worse + 1 if stalled else 0
        if default_orders and worse >= PATIENCE and i + 1 < n_coarse:
            say(f"coarse: {PATIENCE} larger orders did not improve; skipping "
                f"{list(coarse_orders[i + 1:])}")
            break
    if search.best is None:
        raise LqgDesignError(
            "no candidate model could be identified and controlled: pol is too short for the "
            f"orders {list(coarse_orders)} or unsuitable; last error: {search.last_error}")

    if fine:
        best_order, best_fudge = search.best.order, search.best.fudge
        local = np.asarray([f for f in coarse_fudges if abs(math.log10(f / best_fudge)) < 0.6])
        for order in _between(coarse_orders, best_order):
            search.evaluate(order, search.best.horizon, local, "fine")
            say(f"fine: order {order}, best so far {search.best_text()}")
        if method == "subspace":
            b = search.best
            for h in (int(round(b.horizon / math.sqrt(2))), int(round(b.horizon * math.sqrt(2)))):
                search.evaluate(b.order, h, local, "fine")
            say(f"fine: horizons around {b.horizon}, best so far {search.best_text()}")
        search.brent(search.best.order, search.best.horizon)
        say(f"fudge search: best {search.best_text()}")


def _warm_search(search, order, horizon, fudge) -> bool:
    """Step 5 of the module docstring around ``order`` (at ``horizon``, None for each order's
    default) and ``fudge``; False when no candidate could be built."""
    search.exclude_margin = WARM_EXCLUDE_MARGIN

    def at(o, h=horizon, alone=False):
        key = (o, search.horizon(o, h))
        search.screen(*key, "warm", alone)
        return key

    ring = _neighbour_orders(order)
    keys = [at(order)]
    # the lower neighbour first (the cheaper fit): when it is preferred to the previous
    # order the walk goes down, and the upper neighbour is not fitted
    if ring[0] < order:
        keys.append(at(ring[0]))
    choice = search.preferred(keys)
    if ring[-1] > order and (choice is None or choice[0] == order):
        keys.append(at(ring[-1]))
    # the choice at an end of the orders screened: the process may have gained or lost a
    # component, so a step that way; when that end is significantly better than its
    # neighbour (by more than a standard error, not only preferred as the smaller model), a
    # jump of WARM_MAX_STEPS neighbour spacings instead, with the orders between screened
    # only when the jump's order is not preferred
    choice, orders = search.preferred(keys), sorted(k[0] for k in keys)
    side = (None if choice is None or len(orders) < 2 else
            0 if choice[0] == orders[0] else -1 if choice[0] == orders[-1] else None)
    if side is not None:
        end, inner = (at(orders[side]), at(orders[1] if side == 0 else orders[-2]))
        # (a neighbour that could not be built counts as far worse)
        jump = (not np.isfinite(search.screens[inner])
                or search.screens[end] + search.screen_error(end, inner)
                < search.screens[inner])
        path = [orders[side]]
        for _ in range(WARM_MAX_STEPS if jump else 1):
            path.append(_neighbour_orders(path[-1])[side])
        beyond = [o for o in dict.fromkeys(path[1:]) if o not in orders]   # nearest first
        if beyond:
            keys.append(at(beyond[-1]))
            for o in beyond[:-1]:
                if search.preferred(keys)[0] == beyond[-1]:
                    break
                keys.append(at(o))
    choice = search.preferred(keys)
    if choice is None:
        search.exclude_margin = None
        return False
    search.say(f"warm: orders {sorted(k[0] for k in keys)} screened, order {choice[0]} "
               "preferred")
    if search.method == "subspace":
        # a longer past at the chosen order (the previous horizon may have been chosen on a
        # record where the slowest line mattered less)
        longer = at(choice[0], int(round(choice[1] * WARM_HORIZON_FACTOR)), alone=True)
        if search.screens[longer] < search.screens[choice]:
            choice = longer
        search.say(f"warm: horizon {longer[1]} screened at order {choice[0]}; horizon "
                   f"{choice[1]} chosen")
    # the chosen model scored (the next best screened when its noise removal or its
    # controller fails)
    rest = sorted((k for k in search.screens if k != choice
                   and np.isfinite(search.screens[k])), key=search.screens.get)
    for key in [choice] + rest:
        if np.isfinite(search.score(*key, fudge, "warm")):
            break
    if search.best is None:
        search.exclude_margin = None
        return False
    _warm_fudge(search, search.best.order, search.best.horizon)
    search.say(f"warm fudge search: best {search.best_text()}")
    return True


def _warm_fudge(search, order, horizon):
    """The fudge of the warm start at ``(order, horizon)``: a parabola in ``log10(fudge)``
    through the best score so far and the scores :data:`WARM_FUDGE_STEP` decades either
    side, its vertex (within :data:`WARM_FUDGE_SPAN` decades) scored when it is not one of
    the three and predicted lower than their best by :data:`WARM_FUDGE_GAIN`; without a
    minimum between them, the lower side's end of the span."""
    s0, c, d = search.best.score, math.log10(search.best.fudge), WARM_FUDGE_STEP
    sm = search.score(order, horizon, 10.0 ** (c - d), "warm")
    sp = search.score(order, horizon, 10.0 ** (c + d), "warm")
    curvature = sp - 2.0 * s0 + sm
    if not np.all(np.isfinite([sm, sp])):
        return
    if curvature > 0:
        x = c - 0.5 * d * (sp - sm) / curvature
        x = min(max(x, c - WARM_FUDGE_SPAN), c + WARM_FUDGE_SPAN)
        # the parabola's value there: when it is not lower than the best of the three by
        # WARM_FUDGE_GAIN, the replay would not change the choice
        t = (x - c) / d
        predicted = s0 + 0.5 * t * (sp - sm) + 0.5 * t * t * curvature
        if predicted > (1.0 - WARM_FUDGE_GAIN) * min(s0, sm, sp):
            return
    else:
        x = c - WARM_FUDGE_SPAN if sm < sp else c + WARM_FUDGE_SPAN
    if min(abs(x - c), abs(x - c + d), abs(x - c - d)) > FUDGE_XTOL:
        search.score(order, horizon, 10.0 ** x, "warm")


def _neighbour_orders(order: int) -> list[int]:
    """``order`` and its neighbours about :data:`WARM_ORDER_FACTOR` below and above (at
    least one state away; none below 1)."""
    lo = min(order - 1, int(round(order / WARM_ORDER_FACTOR)))
    hi = max(order + 1, int(round(order * WARM_ORDER_FACTOR)))
    return sorted({o for o in (lo, order, hi) if o >= 1})


def _previous(previous, method, m):
    """``previous`` of :func:`design` checked: (order, horizon or None, fudge), or None."""
    if previous is None:
        return None
    if isinstance(previous, Design):
        if previous.method != method:
            raise LqgDesignError(
                f"previous must be a design of the method asked (method={method!r}), got a "
                f"{previous.method!r} design")
        n = int(np.size(previous.noise_var))
        if n != m:
            raise LqgDesignError(
                f"previous must be a design of {m} mode(s) (the columns of pol), got a design "
                f"of {n}")
        order, horizon, fudge = previous.order, previous.horizon, previous.fudge
    elif isinstance(previous, Mapping):
        keys = set(previous)
        missing = sorted({"order", "fudge"} - keys)
        extra = sorted(str(k) for k in keys - {"order", "horizon", "fudge"})
        if missing or extra:
            raise LqgDesignError(
                "previous must be a mapping with the keys 'order', 'fudge' and optionally "
                f"'horizon', got missing {missing}, unknown {extra}")
        order, horizon, fudge = previous["order"], previous.get("horizon"), previous["fudge"]
    else:
        raise LqgDesignError(
            "previous must be None, a Design or a mapping with the keys 'order', 'horizon' "
            f"and 'fudge', got {type(previous).__name__}")
    order = _whole("previous order", order, 1)
    horizon = None if horizon is None else _whole("previous horizon", horizon, 0)
    fudge = v.positive("previous fudge", fudge)
    if method != "subspace" or horizon == 0:
        horizon = None
    return order, horizon, fudge


def previous_from_header(header, mode: int) -> dict:
    """The ``previous=`` of :func:`design` for one mode, from a controller file's header.

    Parameters
    ----------
    header : mapping
        The header of a controller file (:func:`lqgdesign.controllers.load` gives it; a
        FITS header or the NPZ file's JSON dict), with the cards ``KINDi``, ``ORDERi``,
        ``HORIZi`` and ``FUDGEi`` of mode ``i = mode + 1``.
    mode : int
        The mode, counted from 0 (>= 0, below the header's ``NMODES`` when it has one).

    Returns
    -------
    dict
        ``{"order": ORDERi, "horizon": HORIZi, "fudge": FUDGEi}``.

    Raises
    ------
    LqgDesignError
        A header that is not a mapping, a mode out of range, a mode that is not an LQG
        (``KINDi`` other than ``LQG``, e.g. an integrator) or whose cards are missing.
    """
    if not isinstance(header, Mapping) and not hasattr(header, "get"):
        raise LqgDesignError(
            f"header must be a controller file's header (a mapping), got {type(header).__name__}")
    mode = v.integer("mode", mode, minimum=0)
    n_modes = header.get("NMODES")
    if n_modes is not None and mode >= int(n_modes):
        raise LqgDesignError(f"mode must be in [0, {int(n_modes) - 1}] (the header's NMODES is "
                             f"{int(n_modes)}), got {mode}")
    i = mode + 1
    kind = header.get(f"KIND{i}")
    if kind is not None and str(kind).strip().upper() != "LQG":
        raise LqgDesignError(
            f"mode {mode} of the header is not an LQG (KIND{i} = {kind!r}): it has no order, "
            "horizon and fudge to start from")
    missing = [k for k in (f"ORDER{i}", f"FUDGE{i}") if header.get(k) is None]
    if missing:
        raise LqgDesignError(f"header must hold {' and '.join(missing)} for mode {mode} (a "
                             "controller file written from a design), got none")
    horizon = header.get(f"HORIZ{i}")
    return {"order": header[f"ORDER{i}"], "horizon": 0 if horizon is None else horizon,
            "fudge": header[f"FUDGE{i}"]}


def _whole(name, value, minimum):
    """An integer >= ``minimum``; a float with an integral value (a file header's) too."""
    if isinstance(value, (float, np.floating)) and np.isfinite(value) and value == int(value):
        value = int(value)
    return v.integer(name, value, minimum=minimum)


# ---------------------------------------------------------------------- search
@dataclass(frozen=True, eq=False)
class _Candidate:
    order: int
    horizon: int
    fudge: float
    score: float
    variance: np.ndarray
    controller: control.StateSpace
    model_d: DisturbanceModel
    model_p: DisturbanceModel
    noise_used: np.ndarray
    refined: bool


@dataclass(frozen=True, eq=False)
class _Fit:
    model_p: DisturbanceModel
    model_d: DisturbanceModel
    noise_used: np.ndarray
    horizon: int          # 0 for AR
    time: float


class _Search:
    """Bookkeeping of the candidates: fitted models per (order, horizon), scores, the best."""

    def __init__(self, data, n_train, fs, loop, nv, method, say):
        self.data, self.n_train = data, n_train
        self.train = data[:n_train]
        self.fs, self.loop, self.nv, self.method, self.say = fs, loop, nv, method, say
        self.predictors = {}      # (order, horizon) -> ((A, C, K), seconds) or None
        self.identified = {}      # (order, horizon) -> (POL model, seconds) or None
        self.models = {}          # (order, horizon) -> _Fit or None
        self.screens = {}         # (order, horizon) -> held-out prediction error
        self.errors = {}          # (order, horizon) -> its squared errors, frame by frame
        self.projections = {}     # subspace horizon -> (projection, its vector count or None)
        self.rows = []
        self.best = None
        self.last_error = None
        # the noise removal's margin for skipping failing scales (None: remove_noise's own)
        self.exclude_margin = None

    def best_text(self) -> str:
        b = self.best
        if b is None:
            return "none"
        h = f" horizon {b.horizon}" if b.horizon else ""
        return f"order {b.order}{h} fudge {b.fudge:.3g} score {b.score:.5g}"

    def horizons(self, order):
        """The default horizon and those of :data:`HORIZON_TIMES` valid for ``order``."""
        lo, hi = self._horizon_range(order)
        times = (int(round(t * self.fs)) for t in HORIZON_TIMES)
        return sorted({self.horizon(order, None)} | {h for h in times if lo <= h <= hi})

    def horizon(self, order, horizon):
        """The subspace horizon used for ``order``: the default for None, else ``horizon``
        brought into the range the order and the record allow; 0 for AR."""
        if self.method != "subspace":
            return 0
        n, m = self.train.shape
        if horizon is None:
            return default_horizon(order, m, n)
        lo, hi = self._horizon_range(order)
        return int(min(max(horizon, lo), max(hi, lo)))

    def _horizon_range(self, order):
        n, m = self.train.shape
        # subspace needs horizon >= ceil(order / m) + 1 and n >= 20 horizon m + 2 horizon - 1
        return math.ceil(order / m) + 1, (n + 1) // (2 * (10 * m + 1))

    def predictor(self, order, horizon=None, alone=False):
        """``((A, C, K), seconds)``: the predictor of the POL model of ``(order, horizon)``
        fitted on the training part (for subspace, steps 1 to 4 of
        :mod:`lqgdesign.identify._subspace`, without the innovation covariance), cached;
        None when it cannot be built (the error kept in ``last_error``). ``alone``: see
        :meth:`_projection`."""
        key = (order, self.horizon(order, horizon))
        if key not in self.predictors:
            t0 = time.perf_counter()
            try:
                with warnings.catch_warnings():
                    # stability corrections at high orders are expected in a search; the
                    # held-out score judges the corrected model
                    warnings.simplefilter("ignore")
                    if self.method == "subspace":
                        y, _, i = _subspace_check(self.train, self.fs, key[1], order)
                        pred = _subspace_predictor(y, order, i, MAX_RADIUS,
                                                   self._projection(y, i, order, alone))
                        abc = (pred.A, pred.C, pred.K)
                    else:
                        model = ar(self.train, order, fs=self.fs).model
                        form = predictor_form(model)
                        abc = (form.A, form.C, form.K)
                        self.identified[key] = (model, time.perf_counter() - t0)
                self.predictors[key] = (abc, time.perf_counter() - t0)
            except (LqgDesignError, np.linalg.LinAlgError) as exc:
                self.last_error = str(exc)
                self.predictors[key] = None
        return self.predictors[key]

    def identify(self, order, horizon=None):
        """``(model_p, seconds)``: the POL model of ``(order, horizon)`` fitted on the training
        part (:func:`lqgdesign.identify.subspace` or :func:`~lqgdesign.identify.ar`: the
        same result), cached; None when it cannot be built."""
        key = (order, self.horizon(order, horizon))
        if key not in self.identified:
            pred = self.predictor(*key)      # an AR fit leaves its model in identified
            if pred is None:
                self.identified[key] = None
            elif key not in self.identified:
                t0 = time.perf_counter()
                try:
                    y = _subspace_check(self.train, self.fs, key[1], order)[0]
                    self.identified[key] = (_subspace_model(*pred[0], y, self.fs),
                                            pred[1] + time.perf_counter() - t0)
                except (LqgDesignError, np.linalg.LinAlgError) as exc:
                    self.last_error = str(exc)
                    self.identified[key] = None
        return self.identified[key]

    def fit(self, order, horizon=None):
        """The :class:`_Fit` of ``(order, horizon)``: the POL model and its disturbance model
        (the noise removed), cached; None when either cannot be built."""
        horizon = self.horizon(order, horizon)
        key = (order, horizon)
        if key in self.models:
            return self.models[key]
        raw, entry = self.identify(order, horizon), None
        if raw is not None:
            t0 = time.perf_counter()
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    info = _remove_noise(raw[0], self.nv, self.exclude_margin)
                entry = _Fit(raw[0], info.model, np.array(info.noise_var), horizon,
                             raw[1] + time.perf_counter() - t0)
            except (LqgDesignError, np.linalg.LinAlgError) as exc:
                self.last_error = str(exc)
        self.models[key] = entry
        return entry

    def screen(self, order, horizon, stage, alone=False) -> float:
        """The held-out ``delay``-step prediction error of the POL model of ``(order,
        horizon)`` (:func:`lqgdesign.identify.prediction_error` from the end of the training
        part), summed over modes, cached; inf when the model cannot be built. It needs the
        predictor only, not the model's innovation covariance. ``alone``: see
        :meth:`_projection`."""
        horizon = self.horizon(order, horizon)
        key = (order, horizon)
        if key in self.screens:
            return self.screens[key]
        pred, value, n_states, seconds = self.predictor(order, horizon, alone), np.inf, 0, np.nan
        if pred is not None:
            (A, C, K), seconds = pred
            n_states = A.shape[0]
            d = self.loop.delay
            with np.errstate(all="ignore"):
                err = prediction_errors(A, C, K, self.data, d)[self.n_train - d + 1:]
                per_frame = np.sum(err**2, axis=1)
                value = float(np.mean(per_frame))
            if np.isfinite(value):
                self.errors[key] = per_frame
            else:
                value = np.inf
        self.screens[key] = value
        self.rows.append((order, horizon, n_states, np.nan, np.nan, seconds, stage, np.nan,
                          value))
        return value

    def screen_error(self, a, b) -> float:
        """The standard error of the difference of the screens of ``a`` and ``b`` (keys
        ``(order, horizon)``): of the mean of the per-frame difference of their squared
        prediction errors, from :data:`WARM_SE_BATCHES` batch means (robust to the
        errors' correlation over a few frames)."""
        if a == b:
            return 0.0
        d = self.errors[a] - self.errors[b]
        k = d.size // WARM_SE_BATCHES
        means = d[:k * WARM_SE_BATCHES].reshape(WARM_SE_BATCHES, k).mean(axis=1)
        return float(np.std(means, ddof=1) / math.sqrt(WARM_SE_BATCHES))

    def preferred(self, keys):
        """Among the screened ``keys``, the lowest order whose screen is within one standard
        error (:meth:`screen_error`) of the lowest screen; None when none is finite."""
        finite = [k for k in keys if np.isfinite(self.screens[k])]
        if not finite:
            return None
        low = min(finite, key=self.screens.get)
        near = [k for k in finite
                if self.screens[k] <= self.screens[low] + self.screen_error(k, low)]
        return min(near, key=lambda k: (k[0], self.screens[k]))

    def _projection(self, y, i, order, alone):
        """The subspace projection of horizon ``i`` (Hankel covariance, its Cholesky factor
        and the weighted SVD) of the training part ``y``, computed once per horizon and
        shared by every order fitted at it. ``alone``: no other order is expected at this
        horizon, so a new projection keeps only the ``order`` leading singular vectors
        (computed again in full if a larger order comes after all)."""
        projection, top = self.projections.get(i, (None, None))
        if projection is None or (top is not None and order > top):
            top = order if alone and projection is None else None
            projection = _subspace_projection(y, i, "cva", top)
            self.projections[i] = (projection, top)
        return projection

    def score(self, order, horizon, fudge, stage, entry=None, refined=False) -> float:
        entry = entry or self.fit(order, horizon)
        if entry is None:
            self.rows.append((order, self.horizon(order, horizon), 0, fudge, np.inf, np.nan,
                              stage, np.nan, np.nan))
            return np.inf
        try:
            ctrl = lqg(entry.model_d, self.loop, entry.noise_used, fudge=fudge)
            var = replay_variance(ctrl, self.data, self.loop, self.nv, start=self.n_train)
        except (RiccatiError, LqgDesignError, np.linalg.LinAlgError) as exc:
            self.last_error = str(exc)
            var, ctrl = np.full(self.nv.size, np.inf), None
        s = float(np.sum(var))
        if not np.isfinite(s):
            s = np.inf
        self.rows.append((order, entry.horizon, entry.model_d.n_states, fudge, s, entry.time,
                          stage, float(np.min(entry.noise_used / self.nv)),
                          np.nan if refined else self.screens.get((order, entry.horizon),
                                                                   np.nan)))
        if np.isfinite(s) and (self.best is None or s < self.best.score):
            self.best = _Candidate(order, entry.horizon, float(fudge), s, var, ctrl,
                                   entry.model_d, entry.model_p, entry.noise_used, refined)
        return s

    def evaluate(self, order, horizon, fudges, stage):
        """Score the model of ``(order, horizon)`` at the grid minimum over ``fudges``.

        The held-out score is unimodal in ``log(fudge)`` for a given model (too small a
        fudge trusts the model's noise-free prediction too much, too large lets the
        noise through), so the grid is walked instead of scanned: from the grid point
        nearest the best fudge so far (1 at first) downhill to a grid point lower than
        both its neighbours, 3 or 4 evaluations instead of the 11 of the default grid.
        A start without a finite score scans the whole grid.
        """
        if self.fit(order, horizon) is None:
            self.rows.append((order, self.horizon(order, horizon), 0, np.nan, np.inf, np.nan,
                              stage, np.nan, np.nan))
            return
        grid = [float(f) for f in fudges]
        ref = self.best.fudge if self.best is not None else 1.0
        i0 = int(np.argmin([abs(math.log(f / ref)) for f in grid]))
        scores = {}

        def at(i):
            if i not in scores:
                scores[i] = self.score(order, horizon, grid[i], stage)
            return scores[i]

        if len(grid) <= 3 or not np.isfinite(at(i0)):
            for i in range(len(grid)):
                at(i)
            return
        for step in (-1, 1):
            i = i0
            while 0 <= i + step < len(grid) and at(i + step) < scores[i]:
                i += step
            if i != i0:           # went downhill this way: the other side is uphill
                return

    def brent(self, order, horizon, entry=None, refined=False, stage="brent", span=0.5):
        """Bounded Brent search of log10(fudge) within ``span`` decades of the best fudge."""
        c = math.log10(self.best.fudge)
        res = so.minimize_scalar(
            lambda lf: self.score(order, horizon, 10.0**lf, stage, entry, refined),
            bounds=(c - span, c + span), method="bounded",
            options={"xatol": FUDGE_XTOL, "maxiter": 20})
        return res

    def refine_best(self, delay):
        b = self.best
        t0 = time.perf_counter()
        try:
            result = refine_model(b.model_p, self.train, steps=delay)
        except LqgDesignError as exc:
            self.say(f"refinement not possible ({exc}); kept the model")
            return
        if not result.accepted:
            self.say("refinement did not lower the validation prediction error; kept the model")
            return
        try:
            info = remove_noise(result.model, self.nv)
        except (LqgDesignError, np.linalg.LinAlgError) as exc:
            self.say(f"the refined model's noise could not be removed ({exc}); kept the model")
            return
        entry = _Fit(result.model, info.model, np.array(info.noise_var), b.horizon,
                     time.perf_counter() - t0)
        for f in (b.fudge / 3, b.fudge, b.fudge * 3):
            self.score(b.order, b.horizon, f, "refined", entry, True)
        if self.best.refined:
            self.brent(b.order, b.horizon, entry, True, "refined")


def _between(grid, best):
    """Orders strictly between ``best``'s neighbours in ``grid`` (geometric midpoints)."""
    grid = sorted(set(int(g) for g in grid))
    i = grid.index(best)
    out = []
    for j in (i - 1, i + 1):
        if 0 <= j < len(grid):
            lo, hi = sorted((grid[j], best))
            mids = {int(round(math.sqrt(lo * hi))),
                    int(round(lo + (hi - lo) / 4)), int(round(hi - (hi - lo) / 4))}
            out += [o for o in sorted(mids) if lo < o < hi]
    return sorted(set(out))


# ---------------------------------------------------------------------- inputs
def _input(pol, fs, delay, *, stacklevel=4):
    """The POL array (2-D, outliers repaired, mean removed), fs, delay and the mask of the
    repaired samples, from an array or a Telemetry; an
    :class:`~lqgdesign.errors.OutlierWarning` (at ``stacklevel``) when outliers were
    repaired (:func:`lqgdesign.identify.find_outliers`)."""
    name, offset = "pol", 0
    if isinstance(pol, Telemetry):
        t_fs, t_delay = pol.fs, pol.delay
        if fs is not None and abs(v.positive("fs", fs) - t_fs) > 1e-9 * t_fs:
            raise LqgDesignError(f"fs ({fs}) must match the telemetry's fs ({t_fs:g} Hz)")
        if delay is not None and v.integer("delay", delay, minimum=1) != t_delay:
            raise LqgDesignError(f"delay ({delay}) must match the telemetry's delay ({t_delay})")
        # POL row i is p_{i + delay}: name the telemetry's frames
        fs, delay, pol = t_fs, t_delay, pol.pol()
        name, offset = "telemetry POL", t_delay
    if fs is None:
        raise LqgDesignError("fs must be given (the frame rate in Hz, > 0) for an array pol")
    fs = v.positive("fs", fs)
    delay = v.integer("delay", 2 if delay is None else delay, minimum=1)
    data = v.series("pol", pol, min_length=DESIGN_MIN_STEPS)
    # before the mean is removed: one 1e300 sample would take every other sample's digits
    data, mask = _repair_record(data, name=name, offset=offset, stacklevel=stacklevel)
    mask.setflags(write=False)
    return v.centred_series("pol", data, min_length=DESIGN_MIN_STEPS), fs, delay, mask


def _noise_var(data, fs, noise_var) -> np.ndarray:
    """``noise_var`` checked per mode, or estimated from the POL when None."""
    m = data.shape[1]
    if noise_var is not None:
        return v.per_mode("noise_var", noise_var, m)
    nv = np.asarray(noise_variance(data, fs=fs), dtype=float).reshape(m)
    if not np.all(np.isfinite(nv) & (nv > 0)):
        raise LqgDesignError(
            f"the estimated noise variance must be finite and > 0, got {nv}; pass noise_var")
    return nv


def _orders(orders, m, method):
    if orders is None:
        if method == "subspace" and m > 1:
            # joint model of m modes: the same grid in states per mode
            return tuple(sorted({o * m for o in COARSE_ORDERS}))
        return COARSE_ORDERS
    arr = np.atleast_1d(np.asarray(orders, dtype=object))
    if arr.ndim != 1 or arr.size == 0:
        raise LqgDesignError(
            f"orders must be a non-empty sequence of integers >= 1, got {orders!r}")
    return tuple(sorted({v.integer("orders", o, minimum=1) for o in arr}))


def _fudges(fudges):
    if fudges is None:
        return COARSE_FUDGES
    arr = np.atleast_1d(np.asarray(fudges, dtype=object))
    if arr.ndim != 1 or arr.size == 0:
        raise LqgDesignError(f"fudges must be a non-empty sequence of numbers > 0, got {fudges!r}")
    return tuple(sorted({v.positive("fudges", f) for f in arr}))


def _progress(progress):
    if progress is None or progress is False:
        return lambda msg: None
    if progress is True:
        return lambda msg: print(f"[lqgdesign.design] {msg}", flush=True)
    if callable(progress):
        return progress
    raise LqgDesignError(f"progress must be None, a bool or a callable, got {progress!r}")
