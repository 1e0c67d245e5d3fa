"""The supervisor of a running loop: telemetry window -> POL -> per-mode re-design -> guard.

One :class:`Supervisor` serves a simulation (``lqgdesign.simulate(..., supervisor=)``) and a
real RTC's supervision computer: every ``interval`` seconds it is handed the last ``window``
seconds of telemetry and the running controller (:meth:`Supervisor.update`), and between
updates the newest frames (:meth:`Supervisor.observe`, which says when an early update is
due). An update

1. checks the window: the first one fixes the loop's rate and delay, a later one at another
   rate, delay or number of modes is refused; a window with lost frames (``valid``) is
   skipped; glitches are repaired (:func:`lqgdesign.identify.find_outliers`, as
   :func:`design` does) and counted in the reason;
2. with a probe running, estimates the optical-gain mismatch ``og`` on the window
   (:func:`lqgdesign.identify.optical_gain`) and takes that window's estimate as ``og_est``
   (no smoothing: the windows already overlap, and a smoothed estimate would lag an og
   that drifts; an estimate whose standard error exceeds :data:`OG_MAX_REL_STD` of it is
   not used);
3. reconstructs the POL ``p_k = y_k / og_est + u_{k-delay}`` and designs each mode on its
   own (:func:`design`, warm-started with ``previous=`` from that mode's design in the
   running controller: the last accepted update's, or before one the supervisor's
   ``previous``), so that the controller stays decoupled;
4. assembles the block-diagonal controller and scales its input by ``1 / og_est``: the
   design works in the POL's og-corrected units, where the measurement is
   ``y' = y / og_est = (og / og_est) (d - u) + w / og_est``, so the controller of the real
   measurement is ``C(z) diag(1 / og_est)``. This is exactly the LQG built with
   ``og_model = og_est`` on the measurement noise ``og_est^2 noise_var_pol``
   (``B = K G``, ``G = diag(1 / og_model)`` in :func:`lqgdesign.lqg`);
5. guards: both controllers are replayed on the same window's POL
   (:func:`lqgdesign.analysis.replay_variance`, the running one with its input scaled by
   ``og_est`` into the POL's units) and scored on the design's held-out part; the new one
   is accepted only if ``sum(new) < (1 - margin) sum(running)`` (the two sums are
   :attr:`Update.scores`) and, with ``og_range``,
   only if every mode's loop is stable for ``og / og_est`` over ``og_range``
   (:func:`lqgdesign.analysis.margins`);
6. gives the new controller's initial state for a bumpless swap
   (:func:`lqgdesign.controllers.transfer_state` over the window, with the probe's samples
   in it, whose phase is read off the commands: see ``Supervisor._probe_samples``);
7. with ``fallback=True``, computes the accepted design's fallback: per mode its model at
   the smallest fudge, from its own up, whose loop amplifies no frequency by more than
   :data:`FALLBACK_PEAK` (``|E| <= 1.5``), the controller a drift detection switches to
   at once (below).

A loop of two actuators (``Supervisor(actuators=(slow, fast), split=F)``, the M5/M4 split
run by :func:`lqgdesign.simulate_split`) is run by a split controller ``S`` (``u_slow``,
``u_fast`` per mode) and records the total correction ``c = G_s u_slow + G_f u_fast`` as
its commands, so the POL of step 3 is ``y / og_est + c_{k-delay}``. The supervisor models
the running loop by ``S`` followed by the actuators, summed,
:func:`lqgdesign.analysis.split_correction`, an ordinary controller from ``y`` to ``c``:
the guard of step 5 replays that for the running controller and
``split_correction(with_split(C_new, F))`` for the new one, whose stability over
``og_range``, drift prediction and (in a re-tune) candidates are taken the same way. The
new controller is delivered split by ``F`` (a split controller does not carry its filter:
the supervisor is given it, and checks it on the running controller), and its state of
step 6 is that of its own realisation (the controller's states, then the filter's; the
actuators' positions are the mirrors' own).
The design itself (step 4) is the one-actuator LQG; the guard scores it with the mirrors.

The drift statistic of :meth:`Supervisor.observe`
--------------------------------------------------
After each update the controller that runs next is replayed on the window's POL. Since the
controller is linear and the loop equation is ``y' = p - u`` (shifted), the replay gives
exactly the measurement ``y' = y / og_est`` that controller would have produced on that
window: its mean square ``sigma^2`` (per mode, after the first quarter of the window,
so that the replay's start-up is left out) is the prediction, and its autocorrelation
``rho_j`` the correlation of ``y'``. The statistic over the last ``N`` frames
(``drift_span`` seconds, 0.5 s by default) is

    S_i = (1 / N) sum_{last N frames} y'_{k,i}^2 / sigma_i^2,

a ratio of two mean squares of correlated Gaussian series. Each is approximated as a
chi-square over its effective degrees of freedom,
``nu(N) = N / (1 + 2 sum_{j=1}^{L} (1 - j / N) rho_j^2)`` (``L = 2 N`` lags, the
variance of a mean square of a Gaussian series), so ``S_i`` follows an ``F(nu(N), nu(n_ref))``
law under no change (``n_ref`` the replayed frames that give ``sigma^2``, which makes the
threshold account for the prediction's own scatter). One window's sample autocorrelation
misses much of the slow residual's correlation (on the MICADO case the degrees of freedom
of a stationary hour came out at 0.5 to 1 times the window's estimate), so both are divided
by :data:`DRIFT_DOF_FACTOR` (3). ``observe`` fires when ``S_i > F^{-1}(1 - alpha)`` for any
mode, with the per-test level ``alpha = drift_rate T_chunk / (3600 n_modes)``
(``T_chunk`` the chunk's duration): by the union bound the false alarms on a stationary
record stay below ``drift_rate`` per hour (tests of overlapping spans are positively
correlated, which makes the bound loose). After an update, no test runs until a full span
of frames recorded under the controller of the prediction has been seen (the running
controller's prediction is kept until the swap, ``latency`` after an accepted update);
after it fires, none until a controller designed after the change has a prediction (those
of before are dropped). An update that is refused leaves the running controller, and the
frames it has run are kept (rescaled when the og estimate changes): only its prediction is
renewed from the newer window. The change is dated by the most likely step in the span's
normalised mean square (``_change_point``, the likelihood ratio of a step in a Gaussian
variance), not to the span's start. What follows a detection is described in
:meth:`Supervisor.observe`:

1. the fallback of the running design, at once (``Update.immediate``: it was computed at
   that design's update, so it needs no computing time), if it scores better than the
   running controller on the frames since the change. The running LQG amplifies a line
   that appears between its model's lines by its ``|E|^2`` there, 10 to 15 between the
   MICADO lines; the fallback by at most ``FALLBACK_PEAK^2 = 2.25``;
2. ``retune_wait`` (0.3 s) after the change, a re-tune of the running models, with a new
   line's frequency read from the frames since the change;
3. ``drift_wait`` (2.5 s) after it, a design from the frames since the change.

Measured on the MICADO case (tip and tilt, magnitude 13.25; the first update from 6 s
of integrator telemetry with a 12-candidate search, then the accepted LQG run on the same
stationary night and observed in 0.1 s chunks, ``drift_rate`` 1 per hour): no false alarm
in 10 min and in one hour (two seeds); a 118 Hz line (damping 0.001) switched on within a
frame is detected 0.1 s after its onset at 2 mas rms (the residual is 4 mas rms), 0.5 s at
1 mas, and not within 20 s at 0.5 mas.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg as sla
import scipy.stats

from .. import _validate as v
from .._files import one_line
from .._linsim import lsim
from ..actuator import Actuator
from ..analysis import margins, open_loop, rejection, replay_variance
from ..analysis._closed_loop import closed_loop_matrices
from ..analysis._split import _actuated
from ..controllers import (
    SplitFilter,
    controller_matrices,
    hybrid,
    integrator,
    lqg,
    transfer_state,
    with_split,
)
from ..controllers._base import as_statespace, mode_matrices, mode_states
from ..errors import LqgDesignError, LqgDesignWarning
from ..identify import optical_gain
from ..loop import Loop
from ..models import DisturbanceModel
from ..probes import SineProbe, probe_frames
from ..telemetry import Telemetry
from ._design import (
    DESIGN_HOLDOUT,
    DESIGN_METHODS,
    DESIGN_MIN_STEPS,
    Design,
    _input,
    _noise_var,
    _previous,
    design,
)
from ._hybrid import HYBRID_LEAK, HybridDesign
from ._probe import design_probe
from ._robust import check_og_range

__all__ = ["DRIFT_DOF_FACTOR", "DRIFT_RATE", "DRIFT_SPAN", "DRIFT_WAIT", "FALLBACK_PEAK",
           "OG_MAX_REL_STD", "PROBE_COST", "PROBE_FREQ_STEP", "RETUNE_DAMPINGS",
           "RETUNE_GAINS", "RETUNE_LINE_CONTRAST", "RETUNE_WAIT", "Supervisor", "Update"]

#: target rate of false drift alarms on a stationary record, per hour (``drift_rate``)
DRIFT_RATE = 1.0
#: seconds of measurements the drift statistic averages (``drift_span``)
DRIFT_SPAN = 0.5
#: seconds of frames after a detected change before the drift update (``drift_wait``)
DRIFT_WAIT = 2.5
#: the drift statistic's degrees of freedom estimated on the window are divided by this
DRIFT_DOF_FACTOR = 3.0
#: an og estimate whose standard error exceeds this fraction of it is not used
OG_MAX_REL_STD = 0.25
#: largest fraction of the residual variance a ``probe="auto"`` probe costs, per mode
PROBE_COST = 0.01
#: Hz between the candidate frequencies of a ``probe="auto"`` probe, from 5 Hz to 0.45 fs
#: (design_probe's default grid of 0.5 Hz costs 8 s for two modes; the cheapest frequency
#: lies between the lines, which are far wider apart)
PROBE_FREQ_STEP = 2.0
#: the precision at which :func:`design_probe` picks the frequency (the amplitude is then
#: rescaled to :data:`PROBE_COST`; the frequency does not depend on the precision)
_PROBE_PRECISION = 0.1
#: integrator gains (leak :data:`HYBRID_LEAK`) among the candidates of a drift re-tune
RETUNE_GAINS = (0.05, 0.1, 0.2, 0.3, 0.4, 0.5)
#: damping ratios of the line a drift re-tune adds to the running model (:meth:`observe`)
RETUNE_DAMPINGS = (0.002, 0.01)
#: smallest ratio of the periodograms after and before the change for a new line
RETUNE_LINE_CONTRAST = 10.0
#: largest |E| (the rejection's modulus, 1 / the modulus margin) of the fallback a drift
#: detection switches to at once (``fallback=True``)
FALLBACK_PEAK = 1.5
#: seconds of frames after a detected change before the re-tune (``retune_wait``): what the
#: strongest new line needs to show in a periodogram (:data:`RETUNE_LINE_CONTRAST`)
RETUNE_WAIT = 0.3
#: points of the frequency grid on which the fallback's peak |E| is sought, and of the finer
#: one between the neighbours of the grid's largest (an LQG's waterbed peaks are tens of Hz
#: wide; the first grid is 0.25 Hz apart at 500 Hz, the second 0.005 Hz)
_PEAK_GRID, _PEAK_REFINE = 1001, 101
#: fewest frames since the change in which a re-tune looks for a new line
_LINE_MIN_FRAMES = 64
#: the options of :func:`design` a Supervisor may pass on (``design_options``)
_DESIGN_OPTIONS = ("orders", "fudges", "method", "refine", "holdout", "fine", "og_range")
#: the errors of a data fault inside an update: recorded, never raised
#: (ValueError: the toolbox's LqgDesignError, and a numerical library's refusal deep inside a
#: design, e.g. a root finder's bracket, which must not stop the loop either)
_FAULTS = (ValueError, np.linalg.LinAlgError, ArithmeticError)

TRIGGERS = ("first", "scheduled", "drift")


@dataclass(frozen=True, eq=False)
class Update:
    """Result of :meth:`Supervisor.update`.

    Attributes
    ----------
    controller : control.StateSpace or None
        The new controller, from the measurement ``y`` to ``u`` (its input scaled by
        ``1 / og_est``), when ``accepted``; None otherwise. With
        ``Supervisor(actuators=, split=)`` it is a split controller
        (:func:`lqgdesign.controllers.with_split` of the design by ``split``: ``u_slow``,
        ``u_fast`` per mode).
    state : (n_states,) array or None
        Its state at the frame after the window's last one, for a bumpless swap
        (:func:`lqgdesign.controllers.transfer_state`: for a split controller its own
        states, the controller's then the split filter's, not the actuators'); None when
        not accepted (or when it could not be computed, which the reason says).
    accepted : bool
        Whether the new controller should replace the running one.
    trigger : str
        ``"first"`` (the supervisor's first update), ``"drift"`` (the first update after
        :meth:`Supervisor.observe` returned True) or ``"scheduled"``.
    reason : str
        One line: why it was accepted or refused (scores, margin, og estimate, repaired
        glitches, the fault that made it skip the window).
    design : Design, HybridDesign or None
        The re-design, in the POL's og-corrected units (its controllers take ``y / og_est``;
        not split, with ``actuators``):
        the :class:`Design` of a one-mode loop, a :class:`HybridDesign` whose every mode is
        under LQG for several modes; None when no design was made (a skipped window, a
        failed design, a drift re-tune, a fallback).
    og_est : (n_modes,) array
        The optical-gain estimate the POL was reconstructed with (and the new controller
        scaled by).
    probe : SineProbe or None
        The probe the loop must run from now on.
    order : (n_modes,) int array
        The order of each mode's new design (0 when none was made; for a drift re-tune,
        the order of the model kept, 0 for an integrator or the running block).
    fudge : (n_modes,) array
        The fudge factor of each mode's new design (NaN when none was made, or for an
        integrator or the running block of a re-tune).
    predicted : (n_modes,) array
        Predicted residual variance of the controller that runs after this update (the new
        one if accepted, else the running one): its held-out replay score on the window;
        NaN when unknown (a skipped window).
    scores : (2,) array
        The two sums the guard compared, ``(new, running)``: the held-out replay scores of
        the new and of the running controller on the window, summed over the modes (the
        numbers of ``reason``; for a drift re-tune or a fallback, over the frames since the
        change);
        NaN where unknown (no new controller was made: a skipped window, a failed design;
        both for a skipped window), inf for a controller whose loop is unstable on the
        window.
    immediate : bool
        True for the fallback a drift detection switches to (computed at an earlier update,
        so no computing time): it takes over at the frame after the window's last one, not
        ``latency`` later. False for every other update.
    """

    controller: control.StateSpace | None
    state: np.ndarray | None
    accepted: bool
    trigger: str
    reason: str
    design: Design | HybridDesign | None
    og_est: np.ndarray
    probe: SineProbe | None
    order: np.ndarray
    fudge: np.ndarray
    predicted: np.ndarray
    scores: np.ndarray
    immediate: bool = False


class Supervisor:
    """Keeps a loop's controller at the bound while the disturbance and the optical gain
    change (see the module docstring for what an update does and the drift statistic).

    Parameters
    ----------
    interval : float
        Seconds between scheduled updates (> 0), read by the caller (the simulator).
    window : float
        Seconds of telemetry each update designs from (> 0; at the loop rate, at least
        ``DESIGN_MIN_STEPS + delay`` frames, checked at the first update).
    latency : float
        Seconds from an accepted update to the swap (>= 0; the computing time), read by the
        caller; the drift statistic waits for it.
    og_range : (float, float), optional
        A new controller is accepted only if every mode's loop is stable for a true
        mismatch ``og / og_est`` anywhere in it (``1e-3 <= lo < 1 < hi <= 1e3`` is not
        required: ``lo < hi`` within the og limits).
    probe : None, SineProbe or "auto"
        None: no probe, ``og_est`` stays 1. A SineProbe: the loop runs it from the start and
        every window's og is estimated with it. ``"auto"``: after the first accepted design,
        a probe is chosen for it (the frequency by :func:`design_probe`, each mode's
        amplitude so that it costs :data:`PROBE_COST` of that mode's predicted residual
        variance) and kept from then on.
    noise_var : float or (n_modes,) array, optional
        Variance of the measurement noise ``w`` of ``y`` (> 0), per mode; the POL's is
        ``noise_var / og_est^2``. None estimates it on every window.
    margin : float
        Relative improvement a new controller must show, in [0, 1).
    drift : bool
        Run the drift statistic in :meth:`observe` (False: observe always returns False).
    drift_rate : float
        Target false alarms per hour of the drift statistic (> 0).
    drift_span : float
        Seconds the drift statistic averages over (> 0).
    drift_wait : float
        Seconds of frames recorded after a detected change before the drift update is due
        (> 0; at least a design's minimum, ``DESIGN_MIN_STEPS + delay`` frames), which
        designs from those frames only (:meth:`observe`).
    fallback : bool
        Switch to the running design's fallback at once on a detection (:meth:`observe`;
        computed at every accepted design, step 7 of the module docstring). False: the
        running controller stays until the re-tune takes over.
    retune_wait : float
        Seconds of frames after a detected change before the re-tune is due (> 0; taken as
        64 frames at least, and ``drift_wait`` at most).
    design_options : mapping, optional
        Options passed to every :func:`design` (keys among ``orders``, ``fudges``,
        ``method``, ``refine``, ``holdout``, ``fine``, ``og_range``), e.g. a small search.
    previous : sequence, optional
        The designs of the controller running before the first update, one entry per mode:
        a one-mode :class:`Design` (of the method :func:`design` is asked for), a mapping
        ``{"order", "horizon", "fudge"}`` (as :func:`previous_from_header` reads from a
        controller file's header) or None (a mode without one: full search). The updates
        warm-start from them (:func:`design` with ``previous=``) until one is accepted, and
        from that update's designs after it; a drift re-tune starts from a :class:`Design`
        entry's model. The number of entries must be the number of modes of the first
        window.
    actuators : (Actuator, Actuator), optional
        ``(slow, fast)``: the two actuators of a loop run by a split controller (the M5/M4
        split, :func:`lqgdesign.simulate_split`), with ``split``. The running controller
        must then be a split controller (``u_slow``, ``u_fast`` per mode), and the
        telemetry's commands ``u`` the total correction ``c = a_slow + a_fast`` (the
        actuators' positions summed, what ``simulate_split`` records). The supervisor models
        the running loop as the split controller followed by the actuators, summed
        (:func:`lqgdesign.analysis.split_correction`): the POL is
        ``y / og_est + c_{k-delay}``, the guard replays and scores both controllers so
        modelled, and ``og_range`` is checked on that loop. None (default): one actuator,
        and a split controller is refused. Not with a ``probe``.
    split : SplitFilter, optional
        With ``actuators`` (and only with them): the split filter every new controller is
        delivered with (:func:`lqgdesign.controllers.with_split`, the plain split), at the
        loop's rate. A split controller does not carry its filter, so the supervisor is
        given it; it must be the running controller's, which every update checks (per mode
        ``u_slow = F (u_slow + u_fast)``; a compensated split is refused).

    Attributes
    ----------
    interval, window, latency : float
        As given.
    probe : SineProbe or None
        The probe the loop must run now.
    loop : Loop or None
        Rate and delay fixed by the first window (og 1); None before it.
    og_est : (n_modes,) array or None
        The current optical-gain estimate (None before the first window).
    designs : tuple of Design or None
        The designs of the running controller's modes (those of the last accepted update;
        None before one, whatever ``previous`` is).
    actuators : (Actuator, Actuator) or None
        ``(slow, fast)`` as given.
    split : SplitFilter or None
        As given.
    n_updates : int
        Calls of :meth:`update` so far.

    Examples
    --------
    The first update from 6 s of integrator telemetry of a 30 Hz vibration (a small
    search through ``design_options``):

    >>> import lqgdesign as lq
    >>> loop = lq.Loop(500.0, delay=2)
    >>> true = lq.DisturbanceModel.vibration(30.0, 0.01, 5.0, fs=500.0)
    >>> integ = lq.integrator(0.4, fs=500.0)
    >>> run = lq.simulate(integ, true.simulate(3000, seed=1), loop, 0.5, seed=2)
    >>> sup = lq.tune.Supervisor(interval=5.0, window=6.0, noise_var=0.5,
    ...                          design_options={"orders": (2, 4), "fine": False})
    >>> up = sup.update(lq.Telemetry.from_simulation(run, loop), integ)
    >>> up.accepted, up.trigger
    (True, 'first')
    >>> ratio = (lq.residual_variance(up.controller, true, loop, 0.5)
    ...          / lq.minimum_variance(true, loop, 0.5))[0]
    >>> bool(ratio < 1.1)
    True
    """

    def __init__(self, *, interval, window, latency=0.0, og_range=None, probe=None,
                 noise_var=None, margin=0.02, drift=True, drift_rate=DRIFT_RATE,
                 drift_span=DRIFT_SPAN, drift_wait=DRIFT_WAIT, fallback=True,
                 retune_wait=RETUNE_WAIT, design_options=None, previous=None,
                 actuators=None, split=None):
        self.interval = v.positive("interval", interval)
        self.window = v.positive("window", window)
        self.latency = v.positive("latency", latency, allow_zero=True)
        self.og_range = None if og_range is None else check_og_range(og_range)
        if not (probe is None or probe == "auto" or isinstance(probe, SineProbe)):
            raise LqgDesignError(f"probe must be None, a SineProbe or 'auto', got {probe!r}")
        self._auto_probe = isinstance(probe, str)
        self.probe = None if self._auto_probe else probe
        self.actuators, self.split = _check_actuators(actuators, split, probe)
        if noise_var is not None:
            nv = np.asarray(noise_var, dtype=float) if v._is_numeric(noise_var) else None
            if nv is None or nv.ndim > 1:
                raise LqgDesignError(
                    f"noise_var must be None, a number or one number per mode, got {noise_var!r}")
            v.per_mode("noise_var", nv, max(nv.size, 1))
        self._noise_var = noise_var
        self.margin = v.positive("margin", margin, allow_zero=True)
        if self.margin >= 1:
            raise LqgDesignError(f"margin must be in [0, 1), got {margin!r}")
        if not isinstance(drift, (bool, np.bool_)):
            raise LqgDesignError(f"drift must be True or False, got {drift!r}")
        self.drift = bool(drift)
        self.drift_rate = v.positive("drift_rate", drift_rate)
        self.drift_span = v.positive("drift_span", drift_span)
        self.drift_wait = v.positive("drift_wait", drift_wait)
        if not isinstance(fallback, (bool, np.bool_)):
            raise LqgDesignError(f"fallback must be True or False, got {fallback!r}")
        self.fallback = bool(fallback)
        self.retune_wait = v.positive("retune_wait", retune_wait)
        if design_options is None:
            design_options = {}
        if not isinstance(design_options, Mapping):
            raise LqgDesignError(f"design_options must be a mapping of design() options "
                                 f"{_DESIGN_OPTIONS}, got {design_options!r}")
        unknown = sorted(set(design_options) - set(_DESIGN_OPTIONS))
        if unknown:
            raise LqgDesignError(f"design_options may hold {_DESIGN_OPTIONS}, got {unknown}")
        self._options = dict(design_options)
        # design()'s default method when design_options names none
        self._warm = _check_previous(previous, self._options.get("method", DESIGN_METHODS[0]))
        self.loop = None
        self.og_est = None
        self.designs = None
        self.n_updates = 0
        self._m = None
        self._drift_due = False      # observe() returned True since the last update
        self._stage = None           # the next step after a change: fallback, retune, design
        self._due = None             # frame (observe's count) at which that step is due
        self._fallback = None        # (block, order, fudge, update) of the running design
        self._retuned = None         # per mode (order, fudge) of an accepted re-tune, or None
        self._next = None            # (prediction, frame) of an accepted controller
        self._frames = 0             # frames fed to observe()
        self._onset = None           # frame (observe's count) of the last change, or None
        self._stat = None
        self._pred = None            # (sigma2, nu_span, nu_ref) of the controller running
        self._skip = 0               # frames observe() leaves out before testing again
        self._buffer = None          # the last span's y'^2, (n_span, n_modes), ring
        self._filled = 0
        self._pos = 0

    # ------------------------------------------------------------------ update
    def update(self, telemetry, controller, *, valid=None) -> Update:
        """Re-design from one window of telemetry; the guard decides on the swap.

        Parameters
        ----------
        telemetry : Telemetry
            The last ``window`` seconds (or more: the last ``window`` are used) of
            measurements and applied commands (probe included; with ``actuators``, the
            total corrections ``a_slow + a_fast``), recorded under ``controller``; its
            ``og_est`` is not used (the supervisor's own estimate is).
        controller : control.StateSpace
            The running controller, from ``y`` to ``u`` at the loop rate; with
            ``actuators``, a split controller (``u_slow``, ``u_fast`` per mode).
        valid : (n_steps,) or (n_steps, n_modes) bool array, optional
            False marks the frames that were lost (their samples are placeholders).

        Returns
        -------
        Update
            Data faults (another rate or delay, lost frames, a record the design refuses, a
            failing design) give ``accepted=False`` with the reason; the running controller
            stays.

        Raises
        ------
        LqgDesignError
            Programming errors: ``telemetry`` not a Telemetry, ``controller`` not a
            controller of the loop's rate and modes (a split controller without
            ``actuators``, a one-output one with them, a split controller not split by
            ``split``), split and actuators that cannot run at the first window's rate,
            ``valid`` not a boolean mask of the telemetry's shape, a ``noise_var`` for
            another number of modes or a ``window`` shorter than the design minimum at the
            first window's rate, a ``previous`` for another number of modes than the first
            window's.
        """
        if not isinstance(telemetry, Telemetry):
            raise LqgDesignError(
                f"telemetry must be a lqgdesign.Telemetry, got {type(telemetry).__name__}")
        mask = self._valid(valid, telemetry)
        trigger = "first" if self.n_updates == 0 else ("drift" if self._drift_due
                                                        else "scheduled")
        self.n_updates += 1
        self._drift_due = False
        m = telemetry.n_modes
        if self.loop is None:
            self._start(telemetry)
        elif (abs(telemetry.fs - self.loop.fs) > 1e-9 * self.loop.fs
              or telemetry.delay != self.loop.delay or m != self._m):
            self._running(controller, self.loop.fs, self._m)
            return self._refused(
                trigger, f"telemetry at {telemetry.fs:g} Hz, delay {telemetry.delay}, "
                f"{m} mode(s) refused: the loop runs at {self.loop.fs:g} Hz, delay "
                f"{self.loop.delay}, {self._m} mode(s); running controller kept")
        fs, delay = self.loop.fs, self.loop.delay
        mats, own = self._running(controller, fs, m)
        n = min(telemetry.n_steps, self._n_window)
        notes, quick, since = [], None, None
        if self._onset is not None:
            since = self._frames - self._onset
            if since >= n:
                self._onset = since = None   # a whole window since the change
        # the steps after a detection (observe): the fallback at once, the re-tune, then
        # the design from the frames since the change; a scheduled update in between
        # leaves them due
        fallback = (trigger == "drift" and self._stage == "fallback" and since is not None
                    and self._fallback is not None)
        if since is not None and not fallback:
            if since >= DESIGN_MIN_STEPS + delay:
                n = since
                notes.append(f"designed from the {n} frames since the change")
            elif trigger == "drift":
                quick = since
        y = telemetry.measurements.reshape(telemetry.n_steps, m)[-n:]
        u = telemetry.commands.reshape(telemetry.n_steps, m)[-n:]
        mask = mask[-n:]
        if not mask.all():
            lost = np.flatnonzero(~mask.all(axis=1))
            return self._refused(
                trigger, f"{lost.size} lost frame(s) in the window (first at frame "
                f"{int(lost[0]) + telemetry.n_steps - n}): window skipped, running "
                "controller kept")
        if n - delay < DESIGN_MIN_STEPS:
            return self._refused(
                trigger, f"window of {n} frames, fewer than the {DESIGN_MIN_STEPS + delay} "
                "a design needs: window skipped, running controller kept")
        window = Telemetry(y, u, fs=fs, delay=delay)
        try:
            if fallback:
                # just detected: the fallback computed with the running design, at once;
                # the re-tune once retune_wait of frames show the new conditions
                self._stage, self._due = "retune", self._onset + self._n_retune
                return self._fall_back(window, mats, trigger, since, notes)
            if quick is not None:
                # too few frames since the change for a design: re-tune the running
                # models now, re-design once drift_wait has passed (observe)
                self._stage, self._due = "design", self._onset + self._n_wait
                return self._retune(window, mats, own, trigger, quick, notes)
            if trigger == "drift" or since == n:
                self._stage = self._due = None      # the last step after a detection
            self._estimate_og(window, notes)
            return self._redesign(window, mats, trigger, notes)
        except _FAULTS as exc:
            return self._refused(trigger, f"window skipped ({_one_line(exc)}); running "
                                 "controller kept")

    def _valid(self, valid, telemetry) -> np.ndarray:
        shape = (telemetry.n_steps, telemetry.n_modes)
        if valid is None:
            return np.ones(shape, dtype=bool)
        arr = np.asarray(valid)
        if arr.dtype != bool or arr.shape not in (shape, shape[:1]):
            raise LqgDesignError(f"valid must be a boolean array of shape {shape[:1]} or "
                                 f"{shape} (the telemetry's frames), got {arr.dtype} "
                                 f"{arr.shape}")
        return np.broadcast_to(arr.reshape(shape[0], -1), shape)

    def _start(self, telemetry):
        """The first window: the loop, the window length and the noise per mode."""
        fs, delay, m = telemetry.fs, telemetry.delay, telemetry.n_modes
        n_window = int(round(self.window * fs))
        if n_window - delay < DESIGN_MIN_STEPS:
            raise LqgDesignError(
                f"window must hold at least {DESIGN_MIN_STEPS + delay} frames at "
                f"{fs:g} Hz ({(DESIGN_MIN_STEPS + delay) / fs:.4g} s, the design minimum), "
                f"got {self.window:g} s")
        if self._noise_var is not None:
            self._noise_var = v.per_mode("noise_var", self._noise_var, m)
        if self._warm is not None and len(self._warm) != m:
            raise LqgDesignError(
                f"previous must hold one entry (a Design, a mapping or None) per mode: "
                f"{m} at the first window, got {len(self._warm)}")
        if self.split is not None:
            if abs(self.split.fs - fs) > 1e-9 * fs:
                raise LqgDesignError(
                    f"split runs at {self.split.fs:g} Hz but the telemetry at {fs:g} Hz: the "
                    "split filter must be built at the loop's rate (split_filter(..., fs=))")
            for name, act in zip(("slow", "fast"), self.actuators, strict=True):
                try:
                    act.matrices(fs=fs)
                except LqgDesignError as exc:
                    raise LqgDesignError(f"actuators ({name}) cannot run at the loop's "
                                         f"{fs:g} Hz: {exc}") from None
        self.loop, self._m, self._n_window = Loop(fs, delay), m, n_window
        self._n_wait = max(int(round(self.drift_wait * fs)), DESIGN_MIN_STEPS + delay)
        self._n_retune = min(max(int(round(self.retune_wait * fs)), _LINE_MIN_FRAMES),
                             self._n_wait)
        self.og_est = np.ones(m)

    def _running(self, controller, fs, m):
        """``(mats, own)``: the running controller from ``y`` to the correction (a split
        controller followed by the actuators, summed), and a split controller's own
        matrices (None for a one-output controller)."""
        if self.actuators is None:
            if (isinstance(controller, control.StateSpace)
                    and controller.noutputs == 2 * controller.ninputs):
                raise LqgDesignError(
                    "controller is a split controller (u_slow, u_fast per mode): the "
                    "supervisor models its two-actuator loop only with "
                    "Supervisor(actuators=(slow, fast), split=...)")
            return controller_matrices(controller, fs=fs, n_modes=m), None
        own = controller_matrices(controller, fs=fs, n_modes=m, split=True)
        if own[3].shape[0] != 2 * m:
            raise LqgDesignError(
                "controller must be a split controller (lqgdesign.controllers.with_split: "
                "u_slow, u_fast per mode) in the two-actuator loop of "
                "Supervisor(actuators=...), got one output per mode")
        _check_split_of(own, self.split, fs)
        return _actuated(controller, *self.actuators, fs)[:4], own

    def _modelled(self, ctrl):
        """``ctrl`` from ``y`` to the correction it makes: itself, or with ``actuators``
        the split controller followed by them, summed (``split_correction``)."""
        if self.actuators is None:
            return ctrl
        return as_statespace(*_actuated(ctrl, *self.actuators, self.loop.fs)[:4],
                             self.loop.fs, name="split_correction")

    def _split(self, ctrl):
        """``ctrl`` as delivered: itself, or with ``actuators`` split by ``split``."""
        return ctrl if self.split is None else with_split(ctrl, self.split)

    def _estimate_og(self, window, notes):
        """The window's og estimate (with a probe running), kept when precise enough."""
        if self.probe is None:
            return
        try:
            est = optical_gain(window, self.probe)
        except LqgDesignError as exc:
            notes.append(f"og not estimated ({_one_line(exc)})")
            return
        og, std = np.asarray(est.og), np.asarray(est.std)
        good = np.isfinite(og) & (og > 0) & (std <= OG_MAX_REL_STD * np.abs(og))
        new = np.clip(np.where(good, og, self.og_est), 1e-3, 1e3)
        if self._buffer is not None:
            # the drift statistic's rows are of y / og_est: in the new estimate's units
            self._buffer *= (self.og_est / new) ** 2
        self.og_est = new
        notes.append("og " + ", ".join(f"{g:.4g}+-{s:.2g}" + ("" if ok else " (not used)")
                                       for g, s, ok in zip(og, std, good, strict=True)))

    def _window_pol(self, window, og):
        """The window's POL at the og estimate ``og`` (glitches repaired, mean removed), its
        noise variance per mode (given or estimated) and the mask of the repaired samples."""
        loop1 = self.loop
        tel = Telemetry(window.measurements, window.commands, fs=loop1.fs, delay=loop1.delay,
                        og_est=og)
        with warnings.catch_warnings():
            # counted in the reason instead of a warning per update
            warnings.simplefilter("ignore", LqgDesignWarning)
            data, _, _, outliers = _input(tel, None, None)
        nv = (_noise_var(data, loop1.fs, None) if self._noise_var is None
              else self._noise_var / og**2)
        return data, nv, outliers

    def _redesign(self, window, mats, trigger, notes) -> Update:
        loop1, m, og = self.loop, self._m, self.og_est.copy()
        data, nv, outliers = self._window_pol(window, og)
        if outliers.any():
            notes.append(f"{int(outliers.sum())} glitch sample(s) repaired")
        holdout = float(self._options.get("holdout", DESIGN_HOLDOUT))
        n_train = data.shape[0] - int(round(holdout * data.shape[0]))
        running = _scaled(mats, og, loop1.fs)           # the running one on y / og_est
        s_run = _score(running, data, loop1, nv, n_train)
        t0 = time.perf_counter()
        designs = []
        for i in range(m):
            try:
                designs.append(self._design_mode(data[:, i], nv[i], i))
            except _FAULTS as exc:
                self._predict(running, data)
                return self._update(None, False, trigger,
                                    f"design of mode {i} failed ({_one_line(exc)}); running "
                                    "controller kept" + _notes(notes), None, og, s_run,
                                    scores=(np.nan, np.sum(s_run)))
        elapsed = time.perf_counter() - t0
        block = hybrid([d.controller for d in designs])
        # the guard, the og_range check and the drift prediction see the loop as run: with
        # actuators, the split controller and its mirrors
        modelled = self._modelled(self._split(block))
        s_new = _score(modelled, data, loop1, nv, n_train)
        new_sum, run_sum = float(np.sum(s_new)), float(np.sum(s_run))
        scores = f"new {new_sum:.4g} vs running {run_sum:.4g}"
        rule = f"(accept if new < (1 - {self.margin:g}) running)"
        if not np.isfinite(new_sum):
            ok, why = False, f"refused: the new controller is unstable on the window; {scores}"
        elif not self._beats(new_sum, run_sum):
            ok, why = False, f"refused: held-out score {scores} {rule}"
        else:
            ok, why = True, f"accepted: held-out score {scores} {rule}"
        if ok and self.og_range is not None:
            lo, hi = self.og_range
            low, high = _stable_og(modelled, loop1)
            if not (low < lo and high > hi):
                ok, why = False, (f"refused: stable for og / og_est in ({low:.3g}, "
                                  f"{high:.3g}), not over og_range ({lo:g}, {hi:g}); {scores}")
        why += f"; design {elapsed:.2g} s"
        des = designs[0] if m == 1 else HybridDesign(
            block, tuple(range(m)), (), tuple(designs), np.zeros(0), float("nan"),
            np.asarray(nv), s_new, None, loop1, elapsed, outliers)
        if not ok:
            self._predict(running, data)
            return self._update(None, False, trigger, why + _notes(notes), des, og, s_run,
                                scores=(new_sum, run_sum))
        new = _scaled(controller_matrices(self._split(block), split=True), 1.0 / og, loop1.fs)
        state = self._state(new, window, _scaled(mats, np.ones(m), loop1.fs), notes)
        self.designs = self._warm = tuple(designs)
        self._retuned = None
        self._predict(modelled, data, accepted=True)
        self._fallback = (self._make_fallback(designs) if self.fallback and self.drift
                          else None)
        if self._auto_probe and self.probe is None:
            self._choose_probe(block, designs, nv, notes)
        return self._update(new, True, trigger, why + _notes(notes), des, og, s_new,
                            state=state, scores=(new_sum, run_sum))

    def _retune(self, window, mats, own, trigger, since, notes) -> Update:
        """The drift update before a design is possible: per mode, the running model's
        LQG at fudges 1 to 1e5 times its own, with and without the strongest new line of
        the frames since the change (``_new_line``; two dampings, two rms), and leaky
        integrators, scored by replaying the window's POL and averaging over the ``since``
        frames since the change; a line's frequency then refined to a quarter of the
        periodogram's bin (the neighbours half a bin either side, at the best damping and
        fudge). The best of each mode (the running block among them) goes to the guard; an
        accepted line makes the next designs start from two more states. With actuators
        every candidate is split and scored with its mirrors, and the running block of a
        mode is the running split controller's (``own``, its split matrices)."""
        loop1, m, og = self.loop, self._m, self.og_est.copy()
        data, nv, _ = self._window_pol(window, og)
        start = max(data.shape[0] - since, 0)
        running = _scaled(mats, og, loop1.fs)
        s_run = _score(running, data, loop1, nv, start)
        if own is None:
            run_mats = controller_matrices(running)
        else:
            run_mats = controller_matrices(_scaled(own, og, loop1.fs), split=True)
        blocks, order, fudge, what = [], np.zeros(m, dtype=np.int64), np.full(m, np.nan), []
        retuned = [None] * m
        for i in range(m):
            run_mode = (mode_matrices(*run_mats, i) if own is None
                        else _split_mode(*run_mats, i))
            cands = [(as_statespace(*run_mode, loop1.fs), "running", 0, np.nan, None)]
            des = None if self._warm is None else self._warm[i]
            if isinstance(des, Design):
                line = _new_line(data[:, i], start, loop1.fs)
                # the line's power is underestimated when the change is dated early (the
                # frames since hold some before it): a larger rms is a candidate too
                lines = [None] if line is None else [None] + [
                    (line[0], zeta, gain * line[1]) for zeta in RETUNE_DAMPINGS
                    for gain in (1.0, 4.0)]
                ladder = [des.fudge * 10 ** (k / 2) for k in range(11)]
                for new in lines:
                    cands += self._retune_candidates(des, new, ladder)
            for g in RETUNE_GAINS:
                cands.append((self._split(integrator(g, fs=loop1.fs, leak=HYBRID_LEAK)),
                              f"integrator {g:g}", 0, np.nan, None))

            def score(c, i=i):
                return float(_score(self._modelled(c), data[:, [i]], loop1, nv[i], start)[0])

            scores = [score(c[0]) for c in cands]
            best = int(np.argmin(scores))
            if cands[best][4] is not None:
                # the line's frequency to a quarter of the periodogram's bin: the
                # neighbours up to half a bin either side, at the best damping and fudge
                freq, zeta, rms = cands[best][4]
                step = loop1.fs / (4 * (data.shape[0] - start))
                for j in (-2, -1, 1, 2):
                    for c in self._retune_candidates(des, (freq + j * step, zeta, rms),
                                                     [cands[best][3]]):
                        cands.append(c)
                        scores.append(score(c[0]))
                best = int(np.argmin(scores))
            ctrl, label, order[i], fudge[i], new = cands[best]
            if new is not None:
                retuned[i] = (int(order[i]) + 2, float(fudge[i]))     # a line: two states
            blocks.append(ctrl)
            what.append(f"mode {i} {label}")
        block = hybrid(blocks) if own is None else _split_blocks(blocks, loop1.fs)
        s_new = _score(self._modelled(block), data, loop1, nv, start)
        head = f"re-tuned on the {since} frames since the change ({', '.join(what)})"
        upd = self._quick_update(block, s_new, s_run, head, window, mats, trigger, og, order,
                                 fudge, notes)
        if upd.accepted:
            self._retuned = retuned
        return upd

    def _quick_update(self, block, s_new, s_run, head, window, mats, trigger, og, order,
                      fudge, notes, *, immediate=False) -> Update:
        """The guard and the update of a drift step's controller ``block`` (as delivered,
        on ``y / og``), accepted when its scores ``s_new`` on the frames since the change
        beat the running one's ``s_run`` (:meth:`_beats`). Accepted, it gets its state for the
        bumpless swap and no drift prediction (the window is mostly of the old conditions:
        the design due drift_wait after the change makes the next one)."""
        new_sum, run_sum = float(np.sum(s_new)), float(np.sum(s_run))
        scores = f"score new {new_sum:.4g} vs running {run_sum:.4g}"
        if not self._beats(new_sum, run_sum):
            return self._update(None, False, trigger, f"refused: {head}; {scores}"
                                + _notes(notes), None, og, s_run, order=order, fudge=fudge,
                                scores=(new_sum, run_sum))
        fs = self.loop.fs
        new = _scaled(controller_matrices(block, split=True), 1.0 / og, fs)
        state = self._state(new, window, _scaled(mats, np.ones(self._m), fs), notes)
        self._pred, self._next, self._buffer = None, None, None
        verdict = "accepted at once" if immediate else "accepted"
        return self._update(new, True, trigger, f"{verdict}: {head}; {scores}" + _notes(notes),
                            None, og, s_new, state=state, order=order, fudge=fudge,
                            scores=(new_sum, run_sum), immediate=immediate)

    def _beats(self, new_sum, run_sum) -> bool:
        """The guard's rule on summed scores: the new one finite and below ``(1 - margin)``
        times the running one's (any finite one beats an unstable loop)."""
        return bool(np.isfinite(new_sum) and (not np.isfinite(run_sum)
                                              or new_sum < (1 - self.margin) * run_sum))

    def _retune_candidates(self, des, line, fudges) -> list:
        """``[(controller, label, order, fudge, line)]``: the LQGs of the design ``des``'s
        model, plus the line ``(freq, damping, rms)`` if not None, at each of ``fudges``
        (split as delivered), those that can be built."""
        model, extra = des.model, ""
        if line is not None:
            if not 0.0 < line[0] < self.loop.fs / 2:
                return []
            model = model + DisturbanceModel.vibration(*line, fs=self.loop.fs)
            extra = f" + line {line[0]:.4g} Hz"
        out = []
        for fudge in fudges:
            try:
                ctrl = self._split(lqg(model, self.loop, des.filter_noise_var, fudge=fudge))
            except _FAULTS:
                continue
            out.append((ctrl, f"fudge {fudge:.3g}{extra}", des.order, fudge, line))
        return out

    def _make_fallback(self, designs):
        """``(block, order, fudge, update)``: per mode, the design's model at the smallest
        fudge ``10^(k/4)`` times its own (``k >= 0``) whose loop has ``|E| <=``
        :data:`FALLBACK_PEAK` at every frequency (its modulus margin at least
        ``1 / FALLBACK_PEAK``; with ``og_range``, also stable over it), side by side; None
        when a mode has none up to ``1e5`` times its fudge. A new line is then amplified
        by at most ``FALLBACK_PEAK^2`` wherever it appears, at the cost of a larger residual
        on the modelled disturbance for the seconds until the re-tune takes over."""
        blocks, fudges = [], []
        for d in designs:
            # every other rung up to the first that meets the conditions, then the one below
            k, hit = next(((k, r) for k in range(0, 21, 2)
                           if (r := self._fallback_rung(d, k)) is not None), (None, None))
            if hit is None:
                return None
            below = self._fallback_rung(d, k - 1) if k > 0 else None
            c, f = below or hit
            blocks.append(c)
            fudges.append(f)
        return (hybrid(blocks), np.array([d.order for d in designs], dtype=np.int64),
                np.array(fudges), self.n_updates)

    def _fallback_rung(self, d, k):
        """``(lqg, fudge)`` of the design ``d`` at fudge ``d.fudge 10^(k/4)`` when its loop
        meets the fallback's conditions (:meth:`_make_fallback`), else None."""
        f = d.fudge * 10 ** (k / 4)
        try:
            c = lqg(d.model, self.loop, d.filter_noise_var, fudge=f)
            modelled = self._modelled(self._split(c))
            if _peak_rejection(modelled, self.loop) > FALLBACK_PEAK:
                return None
            if self.og_range is not None:
                low, high = _stable_og(modelled, self.loop)
                if not (low < self.og_range[0] and high > self.og_range[1]):
                    return None
        except _FAULTS:
            return None
        return c, f

    def _fall_back(self, window, mats, trigger, since, notes) -> Update:
        """The first drift update when a fallback is ready: it replaces the running
        controller at once if it scores better on the ``since`` frames since the change
        (the guard's rule); its state for the bumpless swap as for any update."""
        loop1, og = self.loop, self.og_est.copy()
        data, nv, _ = self._window_pol(window, og)
        start = max(data.shape[0] - max(since, 1), 0)
        s_run = _score(_scaled(mats, og, loop1.fs), data, loop1, nv, start)
        block, order, fudge, made = self._fallback
        block = self._split(block)
        s_new = _score(self._modelled(block), data, loop1, nv, start)
        head = (f"fallback on the {since} frames since the change (the running design's "
                "model at fudge " + ", ".join(f"{f:.3g}" for f in fudge)
                + f", |E| <= {FALLBACK_PEAK:g}, computed at update {made})")
        return self._quick_update(block, s_new, s_run, head, window, mats, trigger, og, order,
                                  fudge, notes, immediate=True)

    def _design_mode(self, pol, nv, i) -> Design:
        """``design()`` of one mode, warm-started from its running design when possible;
        after a re-tune that added a line to it, from two more states and the re-tune's
        fudge (a warm search does not reach that far up on its own)."""
        options = dict(self._options)
        if self._warm is not None:
            options["previous"] = self._warm[i]
            hint = None if self._retuned is None else self._retuned[i]
            if hint is not None and isinstance(self._warm[i], Design):
                options["previous"] = {"order": hint[0], "horizon": self._warm[i].horizon,
                                       "fudge": hint[1]}
        with warnings.catch_warnings():
            # the record was repaired once above; a second pass is counted there
            warnings.simplefilter("ignore", LqgDesignWarning)
            return design(pol, fs=self.loop.fs, delay=self.loop.delay, noise_var=nv,
                          **options)

    def _state(self, new, window, running, notes):
        """The new controller's state for the bumpless swap
        (:func:`lqgdesign.controllers.transfer_state`), the probe's samples in the window
        taken out of the commands."""
        try:
            probe = None if self.probe is None else self._probe_samples(window, running)
            return np.asarray(transfer_state(new, window, probe=probe))
        except _FAULTS as exc:
            notes.append(f"no transfer state ({_one_line(exc)})")
            return None

    def _probe_samples(self, window, running) -> np.ndarray:
        """The probe's samples over the window: its amplitude, and its phase (the window
        does not say which frame of the probe's count it starts at) from the commands.

        With ``u = C y + s`` and ``y = og (d - z^-delay u) + w``, the commands are
        ``u = (I + L)^{-1} s`` plus disturbance terms, ``L = og z^-delay C`` the running
        loop's open loop: the complex amplitude of ``s`` at the probe's frequency is
        ``(I + L(f0)) c_u``, ``c_u = (2 / M) sum_k u_k e^{-j w0 k}`` over the last ``M``
        frames (a whole number of periods), referred to the window's first frame."""
        fs, delay, m = self.loop.fs, self.loop.delay, self._m
        f0, n = self.probe.freq, window.n_steps
        w0 = 2 * np.pi * f0 / fs
        M = probe_frames(n, delay, fs=fs, freq=f0)
        k = np.arange(n - M, n)
        u = window.commands.reshape(n, m)[n - M:]
        cu = (2.0 / M) * (np.exp(-1j * w0 * k) @ u)
        L = np.asarray(open_loop(running, self.loop.with_og(self.og_est), [f0])).reshape(m, m)
        phase = np.angle((np.eye(m) + L) @ cu)
        amp = v.per_mode("probe.amplitude", self.probe.amplitude, m)
        return amp * np.cos(w0 * np.arange(n)[:, None] + phase)

    def _choose_probe(self, block, designs, nv, notes):
        """``probe="auto"``: design_probe's frequency, amplitudes at PROBE_COST per mode."""
        try:
            model = DisturbanceModel.stack([d.model for d in designs])
            fs = self.loop.fs
            pd = design_probe(block, model, self.loop, nv, n_steps=self._n_window,
                              precision=_PROBE_PRECISION,
                              freqs=np.arange(5.0, 0.45 * fs, PROBE_FREQ_STEP))
            # the cost scales as the amplitude squared
            amp = np.asarray(pd.probe.amplitude, dtype=float) * np.sqrt(
                PROBE_COST / np.asarray(pd.cost, dtype=float))
            self.probe = SineProbe(pd.probe.freq, tuple(amp.tolist()))
            notes.append(f"probe {self.probe.freq:g} Hz, amplitude "
                         + ", ".join(f"{a:.3g}" for a in amp))
        except _FAULTS as exc:
            notes.append(f"no probe chosen ({_one_line(exc)})")

    def _refused(self, trigger, reason) -> Update:
        m = self._m or 1
        og = np.ones(m) if self.og_est is None else self.og_est.copy()
        return self._update(None, False, trigger, reason, None, og, np.full(m, np.nan))

    def _update(self, ctrl, accepted, trigger, reason, des, og, predicted, *, state=None,
                order=None, fudge=None, scores=(np.nan, np.nan), immediate=False):
        m = og.size
        if order is not None:
            order, fudge = np.array(order, dtype=np.int64), np.array(fudge, dtype=float)
        elif des is None:
            order, fudge = np.zeros(m, dtype=np.int64), np.full(m, np.nan)
        else:
            parts = [des] if isinstance(des, Design) else list(des.designs)
            order = np.array([d.order for d in parts], dtype=np.int64)
            fudge = np.array([d.fudge for d in parts], dtype=float)
        predicted = np.array(predicted, dtype=float).reshape(m)
        scores = np.array(scores, dtype=float).reshape(2)
        for arr in (og, order, fudge, predicted, scores):
            arr.setflags(write=False)
        if state is not None:
            state.setflags(write=False)
        return Update(ctrl, state, bool(accepted), trigger, reason, des, og, self.probe,
                      order, fudge, predicted, scores, bool(immediate))

    # ------------------------------------------------------------------ drift
    def _predict(self, block, data, *, accepted=False):
        """The drift statistic's prediction for the controller ``block`` (on y / og_est),
        from its replay on the window's POL (module docstring)."""
        pred = self._prediction(block, data)
        swap = int(round(self.latency * self.loop.fs)) + 2 * self.loop.delay
        if accepted and self._pred is not None:
            # the running controller goes on until the swap, latency later; y shows the
            # new one's residual delay frames after that
            self._next = (pred, self._frames + swap)
        elif accepted:
            self._next = None
            self._pred, self._buffer, self._filled, self._pos = pred
            self._skip = swap
        elif (self._buffer is not None and pred[1] is not None
              and pred[1].shape == self._buffer.shape):
            # the running controller goes on: its prediction from the newer window, tested
            # on the frames it has already run (no blind span after a refused update; a
            # controller accepted earlier and not yet swapped in keeps its own)
            self._pred = pred[0]
        else:
            self._pred, self._buffer, self._filled, self._pos = pred

    def _prediction(self, block, data):
        """``(pred, buffer, filled, pos)`` of the drift statistic for ``block``."""
        none = (None, None, 0, 0)
        if not self.drift:
            return none
        n_span = max(int(round(self.drift_span * self.loop.fs)), 2)
        cl = closed_loop_matrices(block, self.loop)
        if not cl.stable:
            return none
        yr = lsim(*cl.block("y", "d"), data)[data.shape[0] // 4:]
        if yr.shape[0] < 2 * n_span:
            return none
        sigma2 = np.mean(yr**2, axis=0)
        if not np.all(np.isfinite(sigma2) & (sigma2 > 0)):
            return none
        lags = min(2 * n_span, yr.shape[0] - 1)
        rho = _autocorrelation(yr, lags)
        # the window's rho misses much of the slow residual's correlation (measured: the
        # degrees of freedom of a stationary hour are 0.5 to 1 times the window's
        # estimate): divided by DRIFT_DOF_FACTOR
        pred = (sigma2, _dof(rho, n_span) / DRIFT_DOF_FACTOR,
                _dof(rho, yr.shape[0]) / DRIFT_DOF_FACTOR, {})
        return pred, np.zeros((n_span, sigma2.size)), 0, 0

    def observe(self, telemetry_chunk) -> bool:
        """Feed the newest frames; True when an early (drift) update is due.

        When the statistic of the module docstring exceeds its threshold, the change is
        dated (the most likely step in the span, ``_change_point``) and three drift updates
        follow, each due when observe returns True:

        1. at once, when the running design has a fallback (``fallback=True``, after a first
           accepted design): the update switches to it at the next frame
           (``Update.immediate``) if it scores better than the running controller on the
           frames since the change (the guard's rule). A new line between the model's lines
           is then amplified by ``FALLBACK_PEAK^2`` at most instead of the running LQG's
           ``|E|^2`` there, during the seconds the re-tune and the design need;
        2. ``retune_wait`` seconds after the change (the first drift update without a
           fallback): a re-tune of the running models (per mode, the running model's LQG at
           fudges 1 to 1e5 times its own, with and without a new line found in the frames
           since the change, and leaky integrators of gains :data:`RETUNE_GAINS`, scored on
           those frames; the guard as for a design);
        3. ``drift_wait`` seconds after the change: that update, and the scheduled ones after
           it until a whole window has passed, design from the frames since the change only
           (a window mostly of the old conditions would give the old model).

        Frames are counted as they are fed, and an update's window is taken to end at the
        last frame fed (as the simulator calls them). Between an accepted update and the
        swap (``latency``) the running controller's prediction goes on being tested, and
        through a refused update (the running controller goes on) on the frames it has run.

        Parameters
        ----------
        telemetry_chunk : Telemetry
            The frames recorded since the last call (the simulator's 0.1 s), at the loop's
            rate and delay; its ``og_est`` is not used.

        Returns
        -------
        bool
            True when an early update is due (then False until the next :meth:`update`).
            Always False before the first update, with ``drift=False``, or for a chunk at
            another rate, delay or number of modes.
        """
        if not isinstance(telemetry_chunk, Telemetry):
            raise LqgDesignError("telemetry_chunk must be a lqgdesign.Telemetry, got "
                                 f"{type(telemetry_chunk).__name__}")
        ch = telemetry_chunk
        if self._next is not None and self._frames >= self._next[1]:
            # the accepted controller has taken over: its prediction from now on
            self._pred, self._buffer, self._filled, self._pos = self._next[0]
            self._next = None
        self._frames += ch.n_steps
        if self.loop is None or self._drift_due:
            return False
        if self._stage is not None:
            # a step after a detection is due (again, if its window was skipped)
            if self._frames >= self._due:
                self._drift_due = True
            return self._drift_due
        if self._pred is None:
            return False
        if (abs(ch.fs - self.loop.fs) > 1e-9 * self.loop.fs or ch.delay != self.loop.delay
                or ch.n_modes != self._m):
            return False
        y2 = (ch.measurements.reshape(ch.n_steps, self._m) / self.og_est) ** 2
        if self._skip:
            cut = min(self._skip, y2.shape[0])
            self._skip -= cut
            y2 = y2[cut:]
        buf = self._buffer
        n_span = buf.shape[0]
        y2 = y2[-n_span:]
        k = y2.shape[0]
        if k == 0:
            return False
        idx = (self._pos + np.arange(k)) % n_span
        buf[idx] = y2
        self._pos = int((self._pos + k) % n_span)
        self._filled = min(self._filled + k, n_span)
        if self._filled < n_span:
            return False
        sigma2, nu, nu_ref, cache = self._pred
        threshold = cache.get(ch.n_steps)
        if threshold is None:
            alpha = self.drift_rate * (ch.n_steps / self.loop.fs) / 3600.0 / self._m
            threshold = cache[ch.n_steps] = scipy.stats.f.isf(alpha, nu, nu_ref)
        stat = np.mean(buf, axis=0) / sigma2
        self._stat = (stat, threshold)
        fired = stat > threshold
        if np.any(fired):
            z = np.roll(buf, -self._pos, axis=0)[:, fired] / sigma2[fired]
            self._onset = self._frames - n_span + _change_point(np.mean(z, axis=1))
            # the predictions were of the conditions before the change
            self._pred = self._buffer = self._next = None
            if self._fallback is not None:
                self._stage, self._due = "fallback", self._frames
            else:
                self._stage, self._due = "retune", self._onset + self._n_retune
            self._drift_due = self._frames >= self._due
            return self._drift_due
        return False


# ---------------------------------------------------------------------- helpers
def _check_previous(previous, method):
    """``Supervisor(previous=)`` checked: a tuple of one-mode Designs, mappings or None."""
    if previous is None:
        return None
    if isinstance(previous, (str, Mapping, Design)) or not isinstance(previous, Sequence):
        raise LqgDesignError(
            "previous must be None or a sequence of one entry per mode (a Design, a mapping "
            f"{{order, horizon, fudge}} or None), got {type(previous).__name__}")
    out = tuple(previous)
    for i, entry in enumerate(out):
        if entry is not None:
            try:
                _previous(entry, method, 1)
            except LqgDesignError as exc:
                raise LqgDesignError(f"previous[{i}]: {exc}") from None
    return out


def _check_actuators(actuators, split, probe):
    """``Supervisor(actuators=, split=)`` checked: ``(None, None)`` or ``((slow, fast),
    split)``."""
    if actuators is None and split is None:
        return None, None
    if actuators is None or split is None:
        raise LqgDesignError(
            "actuators and split go together (the two-actuator loop of a split controller): "
            f"give both or neither, got actuators={actuators!r}, split={split!r}")
    if (not isinstance(actuators, Sequence) or isinstance(actuators, str)
            or len(actuators) != 2 or not all(isinstance(a, Actuator) for a in actuators)):
        raise LqgDesignError(
            f"actuators must be a pair (slow, fast) of lqgdesign.Actuator, got {actuators!r}")
    if not isinstance(split, SplitFilter):
        raise LqgDesignError(
            "split must be a SplitFilter (lqgdesign.controllers.split_filter), got "
            f"{type(split).__name__}")
    if probe is not None:
        raise LqgDesignError(
            f"probe must be None with actuators (the probe is not run in the two-actuator "
            f"loop), got {probe!r}")
    return tuple(actuators), split


#: relative mismatch of ``u_slow`` and ``F (u_slow + u_fast)`` above which the running split
#: controller is taken to be split by another filter than ``Supervisor(split=)`` (the
#: filter's own rounding is under 1e-9 down to its smallest cut-off, ``split_filter``)
_SPLIT_MATCH_RTOL = 1e-6


def _check_split_of(own, split, fs):
    """The running split controller is split by ``split``: per mode, its ``u_slow`` is
    ``F(z)`` times its total command ``u_slow + u_fast`` (the plain split of
    :func:`with_split`), checked at a third of, at and at three times the cut-off."""
    A, B, C, D = own
    m = B.shape[1]
    f = np.array([split.cutoff / 3, split.cutoff, min(3 * split.cutoff, 0.45 * fs)])
    for z in np.exp(2j * np.pi * f / fs):
        with np.errstate(all="ignore"):
            try:
                H = C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B) + D
            except np.linalg.LinAlgError:
                continue                                 # a controller pole on the point
        F = complex(split.lowpass(z))
        slow, total = H[0::2], H[0::2] + H[1::2]            # (m, m): rows per mode
        err = np.abs(slow - F * total)
        if np.any(err > _SPLIT_MATCH_RTOL * np.maximum(np.abs(total), 1e-300)
                  * (np.abs(total) > 1e-12 * np.max(np.abs(total), initial=0.0))):
            raise LqgDesignError(
                f"split (cut-off {split.cutoff:g} Hz) is not the running controller's split "
                "filter: its u_slow is not F (u_slow + u_fast) (another filter, or a "
                "compensated split); give Supervisor(split=) the filter the controller was "
                f"split with (checked at {m} mode(s))")


def _split_mode(A, B, C, D, i):
    """``(A, b, c, d)`` of mode ``i`` of a decoupled split controller (its two outputs
    ``u_slow[i]``, ``u_fast[i]``), on the states linked to its input and outputs
    (``mode_matrices`` for two outputs per mode)."""
    reach = np.abs(C[0::2]) + np.abs(C[1::2])        # either output of each mode
    s = mode_states(A, B, reach, i)
    rows = [2 * i, 2 * i + 1]
    return A[np.ix_(s, s)], B[s][:, [i]], C[rows][:, s], D[rows][:, [i]]


def _split_blocks(blocks, fs) -> control.StateSpace:
    """The one-mode split controllers ``blocks`` side by side (outputs per mode)."""
    mats = [controller_matrices(b, split=True) for b in blocks]
    return as_statespace(*(sla.block_diag(*[mt[k] for mt in mats]) for k in range(4)), fs,
                         name="split_controller")


def _scaled(mats, gain, fs) -> control.StateSpace:
    """The controller ``(A, B, C, D)`` with its input scaled per mode by ``gain``."""
    A, B, C, D = mats
    G = np.diag(np.asarray(gain, dtype=float))
    return as_statespace(A, B @ G, C, D @ G, fs, name="supervised")


def _score(ctrl, data, loop, nv, start) -> np.ndarray:
    """Held-out replay score per mode (inf for a loop unstable on the window)."""
    with np.errstate(over="ignore", invalid="ignore"):
        s = np.asarray(replay_variance(ctrl, data, loop, nv, start=start), dtype=float)
    return np.where(np.isfinite(s), s, np.inf)


def _autocorrelation(x, lags) -> np.ndarray:
    """Sample autocorrelation ``rho_j``, j = 0 .. lags, per column (FFT, biased)."""
    n = x.shape[0]
    x = x - x.mean(axis=0)
    size = 1 << int(math.ceil(math.log2(2 * n)))
    f = np.fft.rfft(x, size, axis=0)
    acf = np.fft.irfft(np.abs(f) ** 2, size, axis=0)[:lags + 1]
    return acf / acf[:1]


def _dof(rho, n) -> np.ndarray:
    """Effective degrees of freedom of a mean square of ``n`` frames of a Gaussian series
    with autocorrelation ``rho``: ``n / (1 + 2 sum_j (1 - j / n) rho_j^2)``."""
    j = np.arange(1, rho.shape[0])[:, None]
    w = np.clip(1 - j / n, 0, None)
    return n / (1 + 2 * np.sum(w * rho[1:] ** 2, axis=0))


def _new_line(pol, start, fs):
    """``(freq, rms)`` of the strongest line that appeared in ``pol`` at row ``start``, or
    None: the largest excess above 5 Hz of the Hann periodogram of the ``n`` rows after
    ``start`` over the average periodogram (same window, half-overlapping segments) of the
    rows before it, where it is :data:`RETUNE_LINE_CONTRAST` times that average or more;
    its power the excess over +-2 bins of the window's main lobe."""
    n = pol.shape[0] - start
    if n < _LINE_MIN_FRAMES or start < 2 * n:
        return None
    size = 1 << int(math.ceil(math.log2(8 * n)))
    win = np.hanning(n)
    scale = 2.0 / (fs * np.sum(win**2))          # one-sided PSD

    def periodogram(x):
        return scale * np.abs(np.fft.rfft(win * (x - x.mean()), size)) ** 2

    post = periodogram(pol[start:])
    pre = np.mean([periodogram(pol[k:k + n]) for k in range(0, start - n + 1, n // 2)],
                  axis=0)
    f = np.fft.rfftfreq(size, 1.0 / fs)
    ok = (f > 5.0) & (f < 0.49 * fs) & (post >= RETUNE_LINE_CONTRAST * pre)
    if not np.any(ok):
        return None
    j = int(np.argmax(np.where(ok, post - pre, -np.inf)))
    half = 2 * size // n                              # +-2 bins of the short window
    sl = slice(max(j - half, 0), j + half + 1)
    power = float(np.sum(post[sl] - pre[sl]) * (f[1] - f[0]))
    if not power > 0:
        return None
    return float(f[j]), math.sqrt(power)


def _stable_og(ctrl, loop) -> tuple[float, float]:
    """``(low, high)``: the og / og_est interval over which every mode's loop is stable
    (:func:`lqgdesign.analysis.margins`' gain margins)."""
    mg = margins(ctrl, loop)
    return max(g.gain_margin_lower for g in mg), min(g.gain_margin_upper for g in mg)


def _peak_rejection(ctrl, loop) -> float:
    """``max_f |E(f)|`` of a one-mode loop (inf if unstable): the largest on a uniform grid of
    ``_PEAK_GRID`` points from 0 to fs/2, refined on ``_PEAK_REFINE`` between its
    neighbours."""
    if not closed_loop_matrices(ctrl, loop).stable:
        return math.inf
    f = np.linspace(0.0, loop.fs / 2, _PEAK_GRID)
    e = np.abs(np.ravel(rejection(ctrl, loop, f)))
    j = int(np.argmax(e))
    fine = np.linspace(f[max(j - 1, 0)], f[min(j + 1, f.size - 1)], _PEAK_REFINE)
    return float(max(e[j], np.max(np.abs(np.ravel(rejection(ctrl, loop, fine))))))


def _change_point(z) -> int:
    """The row at which the mean of ``z`` (a mean square normalised to 1 before the change)
    most likely rose: the maximum over ``k`` of the log-likelihood ratio of a step in the
    variance of a Gaussian series, ``(n - k) (r_k - 1 - ln r_k)``, ``r_k`` the mean of
    ``z[k:]`` (0 where ``r_k <= 1``)."""
    n = z.shape[0]
    tail = np.cumsum(z[::-1])[::-1] / np.arange(n, 0, -1)
    with np.errstate(divide="ignore"):
        llr = np.where(tail > 1, np.arange(n, 0, -1) * (tail - 1 - np.log(tail)), 0.0)
    return int(np.argmax(llr))


def _one_line(exc) -> str:
    """An exception's message on one line, or its type's name when it has none."""
    return one_line(exc) or type(exc).__name__


def _notes(notes) -> str:
    return "".join(f"; {n}" for n in notes)
