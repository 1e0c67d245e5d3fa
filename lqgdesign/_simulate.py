"""Time-domain closed-loop simulation under the loop convention.

All states and signals are zero before k = 0; for every frame k::

    r_k = d_k - u_{k-1}
    y_k = og_k (d_{k-delay+1} - u_{k-delay}) + w_k
    u_k = controller(y_0 .. y_k) + s_k,  clipped to +-saturation when given

with ``s`` an optional probe (:mod:`lqgdesign.probes`) that the controller does not
see; ``u`` is the applied and recorded command. With a pyramid wavefront sensor in the loop
(``wfs``, :class:`lqgdesign.PyramidWFS`) the measurement is its non-linear response to the
residual it sees, on every channel::

    y_k = og_k P(d_{k-delay+1} - u_{k-delay}) + w_k,   P = wfs.response

(``P(a) = R arcsin(a / R)`` for a modulation radius ``R`` and no blur), and the run
records the optical gain the loop saw (:attr:`SimulationResult.og_seen`).

A linear loop (constant OG, no saturation, no pyramid) runs as an LTI system through a
block (lifted) recursion, with no Python step per sample; a time-varying OG, a saturation
or a pyramid runs the same equations frame by frame. With saturation the controller's
internal state keeps its own, unclipped, command (no anti-windup).

Two routes give the same numbers to rounding. The joint one runs the loop of all the
modes as one system. The block one runs the small loop of each independent block of the
controller (:class:`~lqgdesign.controllers.BlockController`, or the blocks
:func:`~lqgdesign.controllers.as_blocks` finds in a ``StateSpace``) on its own modes'
columns of ``d``, noise and probe (the plant is diagonal in the modes), blocks of one shape
batched, so that time and memory grow linearly with the number of modes. The lifted
recursion's work arrays stay within a memory budget (``memory_bytes``): the block length,
the blocks per chunk and the frames per pass are chosen from it.

An unstable linear loop is simulated as it is (its signals diverge, to inf if
long enough) with an :class:`~lqgdesign.errors.UnstableLoopWarning` (a ``RuntimeWarning``);
a frame-by-frame run (time-varying OG, saturation, pyramid, CLOSE) that overflows gets one
such warning naming the frame.

With a supervisor (``simulate(..., supervisor=sup)``, the object of
``lqgdesign.tune.Supervisor``), the loop runs frame by frame and the running controller
changes during the run; see :func:`simulate` for the timing, and
:mod:`lqgdesign.controllers._transfer` for the shadow run of a controller before it takes
over. The supervisor's schedule (the ``observe`` marks, the updates and their table, the
controller in shadow and its takeover) is one piece, :class:`_Schedule`, shared with the
two-actuator loop of :mod:`lqgdesign._simulate_split`; each loop keeps its own frame
equations.
"""

from __future__ import annotations

import warnings

import numpy as np

from . import _validate as v
from ._blocksim import Sensor, integrator_parts, linear_blocks, stepped_blocks
from ._linalg import spectral_radius
from ._linsim import SIMULATE_MEMORY_BYTES, lsim, plan
from ._pyramid import PyramidWFS
from ._results import SimulationResult, _og_seen_frames
from .analysis._closed_loop import closed_loop_arrays
from .controllers._base import controller_matrices
from .controllers._blocks import BlockController, as_blocks
from .controllers._transfer import shadow_matrices
from .errors import LqgDesignError, UnstableLoopWarning
from .loop import Loop, require_loop
from .probes import SineProbe
from .telemetry import Telemetry

__all__ = ["SIMULATE_MEMORY_BYTES", "SimulationResult", "check_wfs_scenario", "simulate"]

#: the values of ``simulate(..., route=)``
_ROUTES = ("auto", "joint", "blocks")
#: modes from which ``route="auto"`` runs a ``StateSpace`` of several blocks block by block;
#: below, its dense loop is cheap and keeps the numbers of the dense recursion bit for bit
#: (which a recursion re-run outside, of an open-loop unstable controller, may rely on)
_AUTO_BLOCK_MODES = 32

#: seconds between two calls of a supervisor's ``observe`` (the newest frames since the last)
OBSERVE_PERIOD = 0.1
#: longest ``trigger`` and ``reason`` kept in :attr:`SimulationResult.updates`
_TRIGGER_LEN, _REASON_LEN = 9, 200


def _updates_dtype(n_modes: int) -> np.dtype:
    """The dtype of :attr:`SimulationResult.updates` for ``n_modes`` modes."""
    sub = (int(n_modes),)
    return np.dtype([("time", "f8"), ("applied", "f8"), ("accepted", "?"),
                     ("trigger", f"U{_TRIGGER_LEN}"), ("reason", f"U{_REASON_LEN}"),
                     ("order", "i8", sub), ("fudge", "f8", sub), ("og_est", "f8", sub),
                     ("predicted", "f8", sub)])


def simulate(controller, d, loop: Loop, noise_var=0.0, *, noise=None, seed=None,
             og=None, saturation=None, probe=None, adapt=None,
             supervisor=None, wfs=None, route: str = "auto",
             memory_bytes: int = SIMULATE_MEMORY_BYTES) -> SimulationResult:
    """Run the closed loop of ``controller`` on the disturbance series ``d``.

    Parameters
    ----------
    controller : control.StateSpace or BlockController
        Discrete controller from ``y`` to ``u``, ``dt = 1 / loop.fs``.
    d : (n_steps,) or (n_steps, n_modes) array
        The noise-free disturbance series ``d_k``.
    loop : Loop
        Rate, delay and true optical-gain mismatch.
    noise_var : float or (n_modes,) array
        Variance of the white noise ``w`` drawn with ``seed`` (>= 0). Must stay 0
        when ``noise`` is given.
    noise : array shaped like ``d``, optional
        An explicit noise series ``w_k``.
    seed : None, int or numpy.random.Generator
        Source of the noise draw.
    og : (n_steps,) or (n_steps, n_modes) array, optional
        A time-varying true optical-gain mismatch (> 0) that replaces ``loop.og``.
    saturation : float or (n_modes,) array, optional
        Commands are clipped to ``+-saturation`` (> 0).
    probe : SineProbe or array shaped like ``d``, optional
        A known excitation added to the commands (the controller does not see it;
        the recorded command includes it), for measuring the optical gain.
    adapt : lqgdesign.tune.Close, optional
        Adapts the gain of a (leaky) integrator controller frame by frame from the
        measurement (CLOSE); the result's ``gains`` holds the gain of each frame. Any
        object with ``start(gains, loop, leak)`` (the controller's initial gains and leaks
        per mode, and ``loop``) returning a state with ``step(y) -> gains`` is accepted
        (the simulator comes before the tuning stage, so it does not import ``Close``).
    supervisor : lqgdesign.tune.Supervisor, optional
        Re-designs the controller during the run (see below); the result's ``updates``
        lists its updates. Any object with the attributes ``interval``, ``window``
        (> 0) and ``latency`` (>= 0), in seconds, ``probe`` (a ``SineProbe`` or None)
        and the methods ``observe(telemetry) -> bool`` and
        ``update(telemetry, controller, valid=None)`` returning an object like
        ``lqgdesign.tune.Update`` is accepted (the simulator comes before the tuning
        stage). Not with ``adapt`` nor ``probe``: the supervisor's probe runs.
    wfs : lqgdesign.PyramidWFS, optional
        A pyramid wavefront sensor: the measurement becomes ``y_k = og_k
        wfs.response(d_{k-delay+1} - u_{k-delay}) + w_k`` on every channel of ``d`` (``og``
        stays a calibration error on top), and the loop runs frame by frame on the route
        chosen (the response of all the modes at once per frame). ``d`` must then be tip
        and tilt in the pyramid's angle units (an array carries no units:
        :func:`check_wfs_scenario` checks a scenario). The result's ``og_seen`` holds the
        gain the loop saw, per 0.2 s window and mode: ``og`` times ``wfs.gain_seen`` of
        the residual ``d_{k-delay+1} - u_{k-delay}`` the pyramid measured in those frames
        (:attr:`SimulationResult.og_seen`). Without it (None) the loop is linear, as
        before, number for number.
    route : {"auto", "joint", "blocks"}
        ``"joint"``: the loop of all the modes as one system (the dense controller);
        ``"blocks"``: each independent block's loop on its own, batched (no matrix of all
        the modes is built for a ``BlockController``); ``"auto"``: ``"blocks"`` for a
        ``BlockController`` of more than one block or a ``StateSpace`` of more than one
        block on 32 modes or more, else ``"joint"`` (a small dense loop is cheap, and keeps
        the dense recursion's numbers bit for bit). Both give the same numbers to rounding.
        A supervised run is always joint (its controllers change during the run) and
        CLOSE (``adapt``) runs per mode on either.
    memory_bytes : int
        Budget, in bytes (> 0), of the lifted recursion's work arrays (its matrices and
        its chunks' copies of the signals; not the run's own series ``d``, ``r``, ``u``,
        ``y``, each ``n_steps x n_modes`` numbers). Default ``SIMULATE_MEMORY_BYTES``
        (2 GiB). A budget that cannot hold one frame of one block's loop is refused, naming
        the bytes that would. The frame-by-frame routes (og series, saturation, pyramid,
        CLOSE, supervisor) hold only a frame's state besides the series, and do not use it.

    Notes
    -----
    With a supervisor the loop runs frame by frame, starting with ``controller``.
    Frame ``k`` ends at ``t = (k + 1) / fs``; at the end of a frame, in this order:

    1. a controller in shadow advances (fed ``y_k`` and ``u_k - s_k``, the applied command
       without the probe) and, ``latency`` after its update, takes over from the next
       frame on, with its shadow state;
    2. every ``OBSERVE_PERIOD`` (0.1 s, a mark) ``supervisor.observe`` is given the
       ``Telemetry`` of the frames since its last call (``og_est`` 1);
    3. at a mark, right after ``observe``, ``supervisor.update(window, running,
       valid=None)`` is called with the ``Telemetry`` of the last ``window`` seconds (the
       commands include the probe; ``og_est`` 1) and the controller running the loop:
       first at ``t = window``, then ``interval`` after the previous update, or as soon as
       ``observe`` returned True (with at least ``window`` recorded); the schedule
       restarts from every update. The supervisor is busy for ``latency`` after an
       update: a scheduled one falling due meanwhile is made at the first mark after it
       ends, a drift one at once (the earlier update was designed before the change; if the
       drift one is accepted, it replaces the earlier one in shadow, whose ``applied``
       stays NaN and whose reason says it was superseded). Times
       that are not on a mark are taken at the next mark, so every window ends at the
       last frame ``observe`` was given. An accepted update's controller starts from its
       ``state`` (its state at the next frame,
       :func:`lqgdesign.controllers.transfer_state`; zeros if None) and runs in shadow
       for ``latency`` (rounded to frames); with ``latency`` 0, or when the update is
       ``immediate`` (a fallback computed at an earlier update), it takes over at the next
       frame. The update's ``probe`` replaces the running one from the next frame on (a
       ``SineProbe``'s phase is referred to frame 0 of the run, so it stays continuous);
       before the first update the supervisor's ``probe`` runs.

    The running controller keeps its own command in its memory (as without a
    supervisor, no anti-windup under ``saturation``); one in shadow remembers the
    applied command (clipped) without the probe.

    Examples
    --------
    A long run agrees with the exact residual variance to within 5 %, far beyond
    the run's statistical scatter (under 2 % for 100 000 samples):

    >>> import lqgdesign as lq
    >>> loop = lq.Loop(500.0, delay=2)
    >>> model = lq.DisturbanceModel.vibration(20.0, 0.05, 10.0, fs=500.0)
    >>> ctrl = lq.lqg(model, loop, noise_var=1.0)
    >>> run = lq.simulate(ctrl, model.simulate(100_000, seed=1), loop, 1.0, seed=2)
    >>> exact = lq.residual_variance(ctrl, model, loop, 1.0)[0]
    >>> bool(abs(run.rms()[0] ** 2 / exact - 1) < 0.05)
    True
    """
    require_loop(loop)
    if route not in _ROUTES:
        raise LqgDesignError(f"route must be one of {', '.join(map(repr, _ROUTES))}, got "
                             f"{route!r}")
    if (isinstance(memory_bytes, bool) or not isinstance(memory_bytes, (int, np.integer))
            or memory_bytes <= 0):
        raise LqgDesignError(f"memory_bytes must be a whole number of bytes > 0, got "
                             f"{memory_bytes!r}")
    memory_bytes = int(memory_bytes)
    gen = v.rng(seed)
    one_d = np.ndim(d) == 1
    d = v.series("d", d)
    n_steps, m = d.shape
    blocks, mats = _checked_controller(controller, loop.fs, m)
    _check_wfs(wfs)
    w = _noise(noise, noise_var, d, gen)
    og_series = None
    if og is not None:
        og_series = v.series("og", og)
        if og_series.shape[0] != n_steps or og_series.shape[1] not in (1, m):
            raise LqgDesignError(
                f"og must have shape ({n_steps},) or ({n_steps}, {m}), got {np.shape(og)}")
        if np.any(og_series <= 0):
            raise LqgDesignError("og must be > 0 at every sample")
        og_series = np.broadcast_to(og_series, (n_steps, m))
    sat = None if saturation is None else v.per_mode("saturation", saturation, m)
    s = np.zeros((n_steps, m))
    if isinstance(probe, SineProbe):
        s = probe.series(n_steps, fs=loop.fs, n_modes=m)
    elif probe is not None:
        s = v.series("probe", probe, n_modes=m)
        if s.shape[0] != n_steps:
            raise LqgDesignError(f"probe must have {n_steps} samples like d, got {s.shape[0]}")

    og_t = og_series if og_series is not None else np.broadcast_to(loop.og_vector(m), d.shape)
    gains = updates = None
    if supervisor is None and adapt is None and route != "joint":
        if blocks is None:
            blocks = as_blocks(controller, fs=loop.fs)
        if route == "auto" and (sum(gr.n_blocks for gr in blocks.groups) == 1 or (
                not isinstance(controller, BlockController) and m < _AUTO_BLOCK_MODES)):
            route = "joint"
    if route == "joint" and mats is None:
        mats = controller_matrices(controller, fs=loop.fs, n_modes=m)
    if supervisor is not None:
        if adapt is not None or probe is not None:
            raise LqgDesignError(
                "supervisor runs its own controllers and probe: give neither adapt nor probe "
                "with it (the probe goes to the supervisor, e.g. Supervisor(probe=...))")
        r, u, y, updates = _supervised(controller, supervisor, loop, d, w, og_t, sat, wfs)
        _warn_if_diverged(r)
    elif adapt is not None:
        if not hasattr(adapt, "start"):
            raise LqgDesignError(f"adapt must be a lqgdesign.tune.Close, got {adapt!r}")
        leak, g0 = (integrator_parts(blocks) if mats is None else
                    integrator_parts(as_blocks(controller, fs=loop.fs), mats[0].shape[0]))
        r, u, y, gains = _adaptive_integrator(leak, adapt.start(g0, loop, leak), loop.delay,
                                              d, w, og_t, sat, s, wfs)
        _warn_if_diverged(r)
    elif og_series is None and sat is None and wfs is None:
        # a probe s enters the loop as the disturbance d_k - s_{k-1}: r_k = d_k - u_{k-1}
        # - s_{k-1} and y_k = og (d_{k-delay+1} - s_{k-delay} - u_{k-delay}) + w_k
        d_eff = d
        if probe is not None:
            d_eff = d.copy()
            d_eff[1:] -= s[:-1]
        with np.errstate(over="ignore", invalid="ignore"):
            if route == "joint":
                # the budget checked before the closed loop of all the modes is built
                n_cl = mats[0].shape[0] + (2 * loop.delay - 1) * m
                plan(n_cl, 3 * m, 2 * m, n_steps, memory_bytes)
                cl = closed_loop_arrays(*(M[None] for M in mats), loop.og_vector(m)[None],
                                        loop.delay)
                cl = [M[0] for M in cl]
                stable = spectral_radius(cl[0]) < 1.0
                out = lsim(*cl, np.hstack([d_eff, w]), memory_bytes=memory_bytes)
                r, u, y = out[:, :m], out[:, m:2 * m], out[:, 2 * m:]
            else:
                r, u, y, stable = linear_blocks(blocks, loop.delay, loop.og_vector(m), d_eff,
                                                w, memory_bytes)
        if not stable:
            warnings.warn("the closed loop is unstable: the simulated signals diverge "
                          "(check lqgdesign.analysis.is_stable first)", UnstableLoopWarning,
                          stacklevel=2)
        if probe is not None:
            u = u + s
    else:
        if route == "joint":
            r, u, y = _step_by_step(mats, loop.delay, d, w, og_t, sat, s, wfs)
        else:
            r, u, y = stepped_blocks(blocks, loop.delay, d, w, og_t, sat, s, wfs)
        _warn_if_diverged(r)
    seen = None if wfs is None else _og_seen(wfs, r, og_t, loop.delay, loop.fs)
    shape = (lambda a: a[:, 0].copy()) if one_d else (lambda a: np.ascontiguousarray(a))
    return SimulationResult(shape(r), shape(u), shape(y), loop.fs,
                            None if gains is None else shape(gains), updates,
                            None if seen is None else shape(seen))


def _check_wfs(wfs):
    """A pyramid wavefront sensor or None; the toolbox's error naming ``wfs`` for anything
    else."""
    if wfs is not None and not isinstance(wfs, PyramidWFS):
        raise LqgDesignError(f"wfs must be a lqgdesign.PyramidWFS or None, got "
                             f"{type(wfs).__name__}")


#: the Noll indices of tip and tilt, the only modes a pyramid's tip-tilt response applies to
_TIP_TILT = (2, 3)


def check_wfs_scenario(scenario, wfs) -> None:
    """Refuse a pyramid for a scenario whose series are not tip-tilt angles.

    :func:`simulate` applies ``wfs.response``, a tip-tilt response in angle units (mas), to
    every channel of ``d``: an array carries no units, so the layers that take a scenario
    (the CLI, the studies) check it here first.

    Parameters
    ----------
    scenario : lqgdesign.scenarios.Scenario or Night
        The scenario to run; its ``unit`` must be ``"mas"`` and its ``modes`` tip and tilt
        (Noll 2 and 3, either or both).
    wfs : lqgdesign.PyramidWFS or None
        The sensor; None (the linear sensor) passes any scenario.

    Raises
    ------
    LqgDesignError
        When ``wfs`` is not a pyramid, the scenario is not in mas (e.g. the high orders, in
        nm of wavefront) or has modes beyond tip-tilt.
    """
    if wfs is None:
        return
    _check_wfs(wfs)
    unit = getattr(scenario, "unit", None)
    modes = getattr(scenario, "modes", None)
    if unit is None or modes is None:
        raise LqgDesignError(f"scenario must be a lqgdesign.scenarios Scenario or Night (with "
                             f"unit and modes), got {type(scenario).__name__}")
    if unit != "mas":
        raise LqgDesignError(f"scenario is in {unit!r}: a pyramid wfs measures tip and tilt in "
                             f"mas (its response is an angle's), so wfs needs a scenario in "
                             f"'mas'")
    beyond = [int(j) for j in np.atleast_1d(modes) if int(j) not in _TIP_TILT]
    if beyond:
        raise LqgDesignError(f"scenario has modes {beyond} beyond tip-tilt (Noll 2, 3): a "
                             f"pyramid wfs's response is tip-tilt's, so wfs needs a tip-tilt "
                             f"scenario")


def _og_seen(wfs, r, og_t, delay, fs):
    """The optical gain the loop saw, ``(n_windows, n_modes)`` (see
    :attr:`SimulationResult.og_seen`).

    The pyramid measured ``e_k = d_{k-delay+1} - u_{k-delay} = r_{k-delay+1}`` in frame
    ``k`` (zero for ``k < delay - 1``); window ``i`` holds frames ``i n_w .. (i + 1) n_w -
    1``, and its gain is the window's mean ``og_k`` times ``wfs.gain_seen`` of its ``e``.
    """
    n_steps, m = r.shape
    n_w = _og_seen_frames(fs)
    n_win = n_steps // n_w
    rows = n_win * n_w
    e = np.zeros((rows, m))
    e[delay - 1:] = r[:max(rows - delay + 1, 0)]
    # frames on axis 0, one column per (window, mode): gain_seen averages each column
    cols = e.reshape(n_win, n_w, m).transpose(1, 0, 2).reshape(n_w, n_win * m)
    og_mean = np.asarray(og_t[:rows]).reshape(n_win, n_w, m).mean(axis=1)
    seen = np.full(n_win * m, np.nan)
    finite = np.all(np.isfinite(cols), axis=0)
    if np.any(finite):
        with np.errstate(over="ignore"):     # a diverging run's residual, huge but finite
            seen[finite] = np.asarray(wfs.gain_seen(cols[:, finite]), dtype=float)
    return seen.reshape(n_win, m) * og_mean


def _checked_controller(controller, fs, m):
    """``(blocks, mats)``: a block controller as it is (``mats`` None: its dense matrices
    are built only for a route that needs them), or a ``StateSpace``'s matrices (``blocks``
    None), checked against the loop's rate and ``m`` modes."""
    if isinstance(controller, BlockController):
        blocks = as_blocks(controller, fs=fs)
        if blocks.n_modes != m:
            raise LqgDesignError(
                f"controller has {blocks.n_modes} channel(s), the disturbance {m}")
        return blocks, None
    return None, controller_matrices(controller, fs=fs, n_modes=m)


def _noise(noise, noise_var, d, seed):
    """The noise series: ``noise`` checked against ``d``, or drawn with ``noise_var``."""
    n_steps, m = d.shape
    if noise is not None:
        if np.any(np.asarray(noise_var) != 0):
            raise LqgDesignError("give either noise_var or noise, not both")
        w = v.series("noise", noise, n_modes=m)
        if w.shape[0] != n_steps:
            raise LqgDesignError(f"noise must have {n_steps} samples like d, "
                                 f"got {w.shape[0]}")
        return w
    sd = np.sqrt(v.per_mode("noise_var", noise_var, m, allow_zero=True))
    return v.rng(seed).standard_normal((n_steps, m)) * sd if np.any(sd) else np.zeros_like(d)


@np.errstate(over="ignore", invalid="ignore")
def _step_by_step(mats, delay, d, w, og_t, sat, s, wfs=None):
    """The loop equations frame by frame (time-varying OG, saturation, a pyramid ``wfs``;
    a diverging loop overflows quietly and the caller warns once)."""
    A, B, C, D = mats
    n_steps, m = d.shape
    x = np.zeros(A.shape[0])
    u_hist = np.zeros((n_steps + delay, m))   # u_hist[k + delay] = u_k; zeros before 0
    r, u, y = (np.empty((n_steps, m)) for _ in range(3))
    sensor = None if wfs is None else Sensor(wfs, d, u_hist, delay)
    for k in range(n_steps):
        j = k - delay + 1
        dk = d[j] if j >= 0 else 0.0
        y[k] = og_t[k] * (dk - u_hist[k] if sensor is None else sensor(k)) + w[k]
        uk = C @ x + D @ y[k] + s[k]
        x = A @ x + B @ y[k]
        if sat is not None:
            uk = np.clip(uk, -sat, sat)
        u[k] = uk
        u_hist[k + delay] = uk
        r[k] = d[k] - u_hist[k + delay - 1]
    return r, u, y


def _supervisor_times(supervisor, fs, delay):
    """``(interval, window, latency, observe)`` of a supervisor in frames, checked."""
    missing = [a for a in ("interval", "window", "latency", "update", "observe")
               if not hasattr(supervisor, a)]
    if missing:
        raise LqgDesignError(
            f"supervisor must be a lqgdesign.tune.Supervisor (interval, window, latency, "
            f"update, observe), got {type(supervisor).__name__} without {', '.join(missing)}")
    frames = {}
    for name in ("interval", "window", "latency"):
        value = v.positive(f"supervisor.{name}", getattr(supervisor, name),
                           allow_zero=name == "latency")
        frames[name] = int(round(value * fs))
    if frames["window"] <= delay:
        raise LqgDesignError(
            f"supervisor.window must span more than delay = {delay} frames at {fs:g} Hz, got "
            f"{supervisor.window!r} s")
    # every call of observe gets more than delay frames (a Telemetry needs them)
    observe = max(int(round(OBSERVE_PERIOD * fs)), delay + 1)
    return max(frames["interval"], 1), frames["window"], frames["latency"], observe


def _probe_series(probe, n_steps, fs, m, what):
    """A probe's samples over the whole run (frame 0 on), or None for no probe."""
    if probe is None:
        return None
    if not isinstance(probe, SineProbe):
        raise LqgDesignError(f"{what} must be a lqgdesign.SineProbe or None, got "
                             f"{type(probe).__name__}")
    return probe.series(n_steps, fs=fs, n_modes=m)


def _per_mode_field(value, m, dtype, fill):
    """An update's per-mode field as a (m,) array (``fill`` where it gave none)."""
    if value is None:
        return np.full(m, fill, dtype=dtype)
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.size not in (1, m):
        raise LqgDesignError(f"supervisor.update gave {arr.size} values per mode field, "
                             f"the loop has {m} mode(s)")
    arr = np.broadcast_to(arr, (m,))
    if np.dtype(dtype).kind == "i":
        return np.where(np.isfinite(arr), arr, fill).astype(dtype)
    return arr.astype(dtype)


def _accepted_controller(update, fs, m, *, split=False):
    """The matrices, shadow step ``[A_o, B_y, B_u]`` and initial state of an accepted
    update, checked: a one-actuator controller, or with ``split`` a split one (``u_slow``
    and ``u_fast`` per mode)."""
    loop, ctrl = ("the two-actuator loop", "split controller") if split else ("the loop",
                                                                            "controller")
    try:
        mats = controller_matrices(update.controller, fs=fs, n_modes=m, split=split)
        if split and mats[3].shape[0] != 2 * m:
            raise LqgDesignError(f"it has {mats[3].shape[0]} outputs, not u_slow and u_fast "
                                 f"for each of the {m} mode(s)")
    except LqgDesignError as exc:
        raise LqgDesignError(f"supervisor.update accepted a controller {loop} cannot run: "
                             f"{exc}") from None
    n = mats[0].shape[0]
    state = np.zeros(n) if update.state is None else np.asarray(update.state, dtype=float)
    if state.shape != (n,) or not np.all(np.isfinite(state)):
        raise LqgDesignError(f"supervisor.update's state must be a finite ({n},) array (the "
                             f"{ctrl}'s states), got shape {state.shape}")
    return mats, np.hstack(shadow_matrices(update.controller)[:3]), state


class _Schedule:
    """A supervisor's schedule in a frame-by-frame loop: the running controller, the
    ``observe`` marks, the updates, the controller in shadow and its takeover (the timing
    of :func:`simulate`'s Notes), shared by the one-actuator loop (:func:`_supervised`)
    and the two-actuator one (:func:`lqgdesign._simulate_split._supervised_split`).

    The loop owns its frame equations and the series ``y`` and ``commands`` (the commands
    the telemetry records: ``u``, or the correction ``c``), which it fills row by row;
    per frame ``k`` it calls :meth:`command` with ``y_k`` (the running controller's own
    command, whose state advances) and, once ``commands[k]`` is written, :meth:`end_frame`
    with the shadow's input. What differs between the loops comes as arguments:

    split : bool
        The controllers are split ones (``u_slow`` and ``u_fast`` per mode, the
        two-actuator loop), checked so by :func:`_accepted_controller`.
    set_probe : callable ``(probe, end)``
        Given each update's ``probe`` (None included) and the frame from which it runs.
    """

    def __init__(self, supervisor, loop, controller, y, commands, *, split, set_probe):
        self.sup = supervisor
        self.fs, self.delay = loop.fs, loop.delay
        self.interval, self.window, self.latency, self.n_obs = _supervisor_times(
            supervisor, self.fs, self.delay)
        self.y, self.commands, self.m = y, commands, y.shape[1]
        self.split, self.set_probe = split, set_probe
        mats = controller_matrices(controller, fs=self.fs, n_modes=self.m, split=split)
        self._take_over(controller, mats, np.zeros(mats[0].shape[0]))
        self.shadow = None            # (controller, mats, shadow step, state, takeover, row)
        self.rows = []
        self.due_at, self.busy_until, self.drift, self.sane = self.window, 0, False, True

    def _take_over(self, controller, mats, x):
        A, B, C, D = mats
        self.step = np.block([[C, D], [A, B]])    # [u_own; x_{k+1}] = step @ [x_k; y_k]
        self.x, self.running, self.n_out = x, controller, D.shape[0]

    def command(self, yk):
        """The running controller's own command for ``y_k``; its state advances."""
        out = self.step @ np.concatenate([self.x, yk])
        self.x = out[self.n_out:]
        return out[:self.n_out]

    def _telemetry(self, first, last):
        return Telemetry(self.y[first:last], self.commands[first:last], fs=self.fs,
                         delay=self.delay)

    def end_frame(self, k, shadow_input):
        """The end of frame ``k``: the shadow advances on ``y_k`` and ``shadow_input`` (the
        applied command it remembers) and may take over; at a mark, ``observe`` and, when
        due, an update. The supervisor is no longer called once the record holds an
        overflow."""
        end = k + 1                            # frames recorded; the next frame's index
        if self.shadow is not None:
            new, mats, shadow_step, xs, takeover, row = self.shadow
            xs = shadow_step @ np.concatenate([xs, self.y[k], shadow_input])
            self.shadow = (new, mats, shadow_step, xs, takeover, row)
            if end == takeover:
                self._take_over(new, mats, xs)
                self.shadow = None
                self.rows[row]["applied"] = end / self.fs
        if not self.sane:
            return
        if not (np.all(np.isfinite(self.y[k])) and np.all(np.isfinite(self.commands[k]))):
            self.sane = False                  # a diverged record: nothing left to supervise
            return
        if end % self.n_obs:
            return                             # the supervisor acts on the 0.1 s marks
        self.drift = bool(self.sup.observe(self._telemetry(end - self.n_obs, end))) or self.drift
        # a drift update is made at once, even while an earlier one is in its latency: the
        # earlier one was designed before the change (if the drift one is accepted, it
        # replaces the earlier one, which then never takes over)
        if (end < self.window or (end < self.busy_until and not self.drift)
                or not (self.drift or end >= self.due_at)):
            return
        self._update(end)

    def _update(self, end):
        fs, m = self.fs, self.m
        upd = self.sup.update(self._telemetry(end - self.window, end), self.running,
                              valid=None)
        self.drift, self.due_at, self.busy_until = False, end + self.interval, end + self.latency
        accepted = bool(upd.accepted)
        self.rows.append({
            "time": end / fs, "applied": np.nan, "accepted": accepted,
            "trigger": str(getattr(upd, "trigger", ""))[:_TRIGGER_LEN],
            "reason": " ".join(str(getattr(upd, "reason", "")).split())[:_REASON_LEN],
            **{f: _per_mode_field(getattr(upd, f, None), m, t, fill) for f, t, fill
               in (("order", "i8", -1), ("fudge", "f8", np.nan),
                   ("og_est", "f8", np.nan), ("predicted", "f8", np.nan))}})
        self.set_probe(getattr(upd, "probe", None), end)
        if not accepted:
            return
        if self.shadow is not None:            # superseded before it took over
            earlier = self.rows[self.shadow[5]]
            earlier["reason"] = (earlier["reason"] + f"; superseded at {end / fs:.6g} s "
                                 "before its takeover")[:_REASON_LEN]
        mats, shadow_step, xs = _accepted_controller(upd, fs, m, split=self.split)
        self.shadow = (upd.controller, mats, shadow_step, xs, end + self.latency,
                       len(self.rows) - 1)
        if self.latency == 0 or getattr(upd, "immediate", False):
            # takes over at the next frame, as delivered (immediate: computed earlier)
            self._take_over(upd.controller, mats, xs)
            self.shadow = None
            self.rows[-1]["applied"] = end / fs

    def table(self):
        """The updates, :attr:`SimulationResult.updates` (read-only)."""
        dtype = _updates_dtype(self.m)
        table = np.array([tuple(row[f] for f in dtype.names) for row in self.rows],
                         dtype=dtype)
        table.setflags(write=False)
        return table


@np.errstate(over="ignore", invalid="ignore")
def _supervised(controller, supervisor, loop, d, w, og_t, sat, wfs=None):
    """The loop frame by frame under a supervisor (see :func:`simulate`'s Notes); the
    schedule is :class:`_Schedule`'s, this keeps the frame equations and the probe.

    Returns ``(r, u, y, updates)``; a diverging loop overflows quietly (the caller warns
    once) and the supervisor is no longer called once the record holds an overflow.
    """
    n_steps, m = d.shape
    fs, delay = loop.fs, loop.delay
    d_seen = np.vstack([np.zeros((delay - 1, m)), d])   # d_seen[k] = d_{k-delay+1}
    u_hist = np.zeros((n_steps + delay, m))    # applied commands, u_hist[k + delay] = u_k
    r, u, y = (np.empty((n_steps, m)) for _ in range(3))
    s = np.zeros((n_steps, m))                 # the probe, replaced by each update's

    def set_probe(probe, end):
        new_probe = _probe_series(probe, n_steps, fs, m, "supervisor.update's probe")
        s[end:] = 0.0 if new_probe is None else new_probe[end:]

    sched = _Schedule(supervisor, loop, controller, y, u, split=False, set_probe=set_probe)
    first = _probe_series(getattr(supervisor, "probe", None), n_steps, fs, m,
                          "supervisor.probe")
    if first is not None:
        s[:] = first
    sensor = None if wfs is None else Sensor(wfs, d, u_hist, delay)
    for k in range(n_steps):
        y[k] = og_t[k] * (d_seen[k] - u_hist[k] if sensor is None else sensor(k)) + w[k]
        uk = sched.command(y[k]) + s[k]
        if sat is not None:
            uk = np.clip(uk, -sat, sat)
        u[k] = uk
        u_hist[k + delay] = uk
        r[k] = d[k] - u_hist[k + delay - 1]
        sched.end_frame(k, uk - s[k])          # the shadow remembers u_k without the probe
    return r, u, y, sched.table()


def _warn_if_diverged(r):
    """One warning, of the simulator's own, when a frame-by-frame run overflowed."""
    if not np.all(np.isfinite(r)):
        k = int(np.argmax(~np.all(np.isfinite(r.reshape(r.shape[0], -1)), axis=1)))
        warnings.warn(f"the closed loop diverged: the simulated signals overflowed from frame "
                      f"{k} on", UnstableLoopWarning, stacklevel=3)


@np.errstate(over="ignore", invalid="ignore")
def _adaptive_integrator(leak, state, delay, d, w, og_t, sat, s, wfs=None):
    """The loop frame by frame with ``u_k = leak u_{k-1} + g_k y_k`` and ``g`` adapted
    (a diverging loop overflows quietly; the caller warns once)."""
    n_steps, m = d.shape
    u_ctrl = np.zeros(m)
    u_hist = np.zeros((n_steps + delay, m))   # applied commands, u_hist[k + delay] = u_k
    r, u, y, gains = (np.empty((n_steps, m)) for _ in range(4))
    g = state.gains.copy()
    sensor = None if wfs is None else Sensor(wfs, d, u_hist, delay)
    for k in range(n_steps):
        j = k - delay + 1
        dk = d[j] if j >= 0 else 0.0
        y[k] = og_t[k] * (dk - u_hist[k] if sensor is None else sensor(k)) + w[k]
        gains[k] = g
        u_ctrl = leak * u_ctrl + g * y[k]
        uk = u_ctrl + s[k]
        if sat is not None:
            uk = np.clip(uk, -sat, sat)
        u[k] = uk
        u_hist[k + delay] = uk
        r[k] = d[k] - u_hist[k + delay - 1]
        g = state.step(y[k])
    return r, u, y, gains
