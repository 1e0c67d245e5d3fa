"""The HTML report of a controller: one self-contained file, figures inlined as SVG.

:func:`controller_report` gathers what an AO engineer checks before loading a controller
on an RTC (inputs and provenance, identified model against the POL spectrum, the search,
transfer functions, PSDs, margins, the optical-gain sweep against an integrator, a replayed
closed-loop trace, the split actuators' strokes, the residual against the bound, and
warnings), and renders it with the jinja2 template ``templates/report.html.j2``. Nothing in
the page refers to the network; it prints to PDF as it is.

What the telemetry gives (the report's assumptions, stated in the page too):

* the disturbance PSD is the Welch PSD of the POL minus the white noise level
  ``2 noise_var / fs`` (clipped at 1e-6 of its peak), so the residual and the bound drawn
  from it share the Welch resolution (narrow lines are smeared over a bin);
* the replayed residual (:func:`lqgdesign.analysis.replay_variance`) has no such limit;
* the integrator compared with is the one of the best gain per mode on that PSD.
"""

from __future__ import annotations

import datetime
import io
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import jinja2
import numpy as np
from matplotlib.figure import Figure

from .. import _validate as v
from .._files import atomic_write
from .._simulate import simulate
from .._version import VERSION
from ..actuator import Actuator
from ..analysis import (
    margins,
    minimum_variance,
    noise_transfer,
    og_sweep,
    rejection,
    replay_variance,
    residual_psd,
    residual_variance,
    split_analysis,
    split_correction,
    stroke_psd,
)
from ..controllers import integrator
from ..controllers._base import controller_matrices
from ..errors import LqgDesignError
from ..identify import noise_variance, repair_telemetry
from ..loop import Loop, require_loop
from ..telemetry import Telemetry
from ..tune import best_integrator_gain
from ._numbers import NOT_AVAILABLE_NOTE, not_available, ratio_text, rms_text

__all__ = ["REPORT_MODES", "REPORT_OG_RANGE", "controller_report", "save_report"]

#: modes drawn in the per-mode figures (tables list every mode)
REPORT_MODES = 6
#: og interval of the report's OG sweep when none is given: MICADO's 0.3 to 3
REPORT_OG_RANGE = (0.3, 3.0)
#: warn when the replayed residual exceeds the bound by more than this factor
BOUND_WARNING = 1.2
#: warn when the noise estimate exceeds the lowest band of the POL floor by this factor, or
#: when the band medians of the floor's upper half (fs/4 to fs/2) spread by more than it
FLOOR_WARNING = 2.0
_TEMPLATE = "report.html.j2"
#: what ``n/a`` and ``inf`` mean in the margins table
MARGINS_NOTE = ("n/a: the margins of an unstable loop are not defined, nor the crossover "
                "frequency of a loop whose gain stays below 1 (|L| < 1 at every frequency); "
                "inf: nothing limits that margin (no phase crossover for the og factors, no "
                "gain crossover for the phase and delay margins)")


@dataclass
class _Section:
    title: str
    anchor: str
    text: str = ""
    figures: list = field(default_factory=list)
    tables: list = field(default_factory=list)


def controller_report(controller, *, loop: Loop, telemetry: Telemetry | None = None,
                      design=None, noise_var=None, og_range=None, source=None,
                      title: str | None = None, command: str | None = None,
                      noise_source: str | None = None, outliers=None, header=None) -> str:
    """The HTML report of ``controller`` (see the module docstring), as a string.

    Parameters
    ----------
    controller : control.StateSpace
        The controller, or a split controller (two outputs per mode; ideal actuators are
        assumed for the loop, and the strokes section is added).
    loop : Loop
        Rate and delay of the loop (og 1 is the nominal point).
    telemetry : Telemetry, optional
        The closed-loop record the controller is judged against (its POL); without it
        the report holds the controller-only sections (transfer functions, margins).
    design : Design or HybridDesign, optional
        The design that made the controller: its model spectra, search and noise
        variance enter the report.
    noise_var : float or (n_modes,) array, optional
        Noise variance of the telemetry's POL (> 0); default the design's, else
        estimated by :func:`lqgdesign.identify.noise_variance`.
    og_range : (float, float), optional
        Interval of true optical gain for the OG sweep (default :data:`REPORT_OG_RANGE`)
        and for the stability check.
    source : str, optional
        The telemetry file's name and SHA-256, as the provenance section shows them.
    title : str, optional
        Page title.
    command : str, optional
        The command line that made the report.
    noise_source : str, optional
        Where the noise variance came from, as the provenance section says it (default:
        "given", "the design's" or "estimated", after the rule above).
    outliers : bool array, optional
        The POL samples of ``telemetry`` repaired as glitches before the design
        (:func:`lqgdesign.identify.repair_telemetry`; default the design's ``outliers``):
        the report judges the repaired record, as the design did, and says so.
    header : mapping, optional
        The header of the controller's file (``controllers.load(path).header``): the
        provenance section shows the design cards (``ORDERi``, ``HORIZi``, ``FUDGEi``) and
        those of a controller written by the supervisor (``lqgdesign redesign``: the previous
        controller's SHA-256 ``PREVSHA``, the guard's verdict ``GUARD``, its ``MARGIN`` and
        og range ``GUARDLO``/``GUARDHI``, the held-out scores ``SCOREi`` and the frame
        ``S0FRAME`` of the initial state ``S0``). Cards it does not hold are left out.

    Notes
    -----
    Works for any number of modes (1-D telemetry included); the per-mode figures draw the
    first :data:`REPORT_MODES`. A figure of the tables that cannot be computed (a
    replayed variance that is not > 0 once the noise share is removed, an unstable loop)
    is shown as ``n/a`` or ``unstable`` with the reason, never as NaN or a negative number.
    """
    require_loop(loop)
    A, B, C, D = controller_matrices(controller, fs=loop.fs, split=True)
    m = B.shape[1]
    split = C.shape[0] == 2 * m
    ideal = Actuator.ideal()
    total = split_correction(controller, slow=ideal, fast=ideal) if split else controller
    og_lo, og_hi = REPORT_OG_RANGE if og_range is None else og_range
    shown = list(range(min(m, REPORT_MODES)))
    sections, warnings = [], []

    prov = [("controller", f"{m} mode(s), {A.shape[0]} states"
             + (", split into slow and fast outputs" if split else "")),
            ("loop", f"{loop.fs:g} Hz, delay {loop.delay} frames"),
            ("lqgdesign", VERSION),
            ("generated", datetime.datetime.now(datetime.timezone.utc).strftime(
                "%Y-%m-%d %H:%M UTC"))]
    if source:
        prov.insert(0, ("telemetry file", source))
    if command:
        prov.append(("command", command))
    if header is not None:
        prov += _header_provenance(header, m)
    psd_d, nv, pol = None, None, None
    if telemetry is not None:
        if not isinstance(telemetry, Telemetry):
            raise LqgDesignError(f"telemetry must be a Telemetry, got {type(telemetry).__name__}")
        if telemetry.n_modes != m or abs(telemetry.fs - loop.fs) > 1e-9 * loop.fs \
                or telemetry.delay != loop.delay:
            raise LqgDesignError(
                f"telemetry ({telemetry.n_modes} modes at {telemetry.fs:g} Hz, delay "
                f"{telemetry.delay}) must match the controller ({m} modes at {loop.fs:g} Hz, "
                f"delay {loop.delay})")
        if outliers is None:
            outliers = getattr(design, "outliers", None)
        if outliers is not None and np.any(outliers):
            # the record as the design saw it: its glitches repaired
            telemetry, _ = repair_telemetry(telemetry, mask=outliers)
            rows = np.flatnonzero(np.reshape(outliers, (-1, m)).any(axis=1)) + telemetry.delay
            warnings.append(
                f"{int(np.sum(outliers))} POL sample(s) repaired as glitches before the "
                f"design (telemetry frames {', '.join(str(r) for r in rows[:5])}"
                + (" and more" if rows.size > 5 else "") + "): the figures show the repaired "
                "record")
        pol = telemetry.pol().reshape(-1, m)            # (n, 1) for a one-mode record
        pol = pol - pol.mean(axis=0)
        if noise_var is not None:
            nv = v.per_mode("noise_var", noise_var, m)
        elif design is not None:
            nv = np.asarray(design.noise_var, dtype=float)
        else:
            nv = np.asarray(noise_variance(pol, fs=loop.fs), dtype=float).reshape(m)
        psd_pol = telemetry.psd()
        psd_d = telemetry.disturbance_psd(nv)
        prov += [("record", f"{telemetry.n_steps} frames ({telemetry.n_steps / loop.fs:.1f} s), "
                            f"units {telemetry.units}"),
                 ("noise variance", ", ".join(f"{x:.4g}" for x in nv) + " ("
                  + (noise_source or ("given" if noise_var is not None else "the design's"
                                      if design is not None else "estimated")) + ")")]
        warnings += _floor_warnings(psd_pol, nv, loop.fs)
    sections.append(_Section("Inputs and provenance", "inputs", tables=[_table(
        ["item", "value"], prov)]))

    if psd_d is not None:
        sections.append(_Section(
            "POL spectrum and identified model", "model",
            "Welch PSD of the pseudo-open-loop measurements, the spectrum of the model the "
            "design identified (LQG modes), and the white-noise level.",
            [_svg(_model_figure(psd_pol, design, nv, loop.fs, shown))]))
    searches = _designs(design, m)
    if searches:
        sections.append(_Section(
            "Search of order and fudge factor", "search",
            "Held-out score of every candidate of design()'s search, relative to the best "
            "(the chosen one is circled).",
            [_svg(_search_figure(searches))]))
        for label, d in searches:
            fudges = np.unique(d.candidates["fudge"])
            fudges = fudges[np.isfinite(fudges)]      # a warm start's screened-only rows
            if d.fudge in (fudges.min(), fudges.max()) and fudges.size > 1:
                warnings.append(f"{label}: the chosen fudge factor {d.fudge:g} is at the edge "
                                "of the searched grid")

    integ = None
    if psd_d is not None:
        gains = best_integrator_gain(psd_d, loop, nv)
        integ = integrator(gains, fs=loop.fs)
    sections.append(_Section(
        "Rejection and noise transfer functions", "transfer",
        "|E(f)|, from the disturbance to the residual, and |N(f)|, from the measurement noise "
        "to the residual" + (", beside the best integrator's." if integ is not None else "."),
        [_svg(_transfer_figure(total, integ, loop, shown))]))
    if psd_d is not None:
        sections.append(_Section(
            "Open-loop and residual PSDs", "psd",
            "The disturbance PSD estimated from the telemetry and the residual PSDs it gives "
            "under the controller and under the best integrator.",
            [_svg(_psd_figure(total, integ, psd_d, loop, nv, shown))]))

    marg = margins(total, loop)
    rows = []
    for i, mg in enumerate(marg):
        rows.append([i, "yes" if mg.stable else "NO", _margin_text(mg.gain_margin_lower, ".3g"),
                     _margin_text(mg.gain_margin_upper, ".3g"),
                     _margin_text(mg.phase_margin_deg, ".1f"),
                     _margin_text(mg.crossover_hz, ".1f"),
                     _margin_text(mg.delay_margin_frames, ".2f"),
                     _margin_text(mg.modulus_margin, ".2f")])
        if not mg.stable:
            warnings.append(f"mode {i}: the nominal loop is UNSTABLE")
        elif not (mg.gain_margin_lower < og_lo and mg.gain_margin_upper > og_hi):
            warnings.append(f"mode {i}: stable only for og in ({mg.gain_margin_lower:.3g}, "
                            f"{mg.gain_margin_upper:.3g}), not over ({og_lo:g}, {og_hi:g})")
        elif mg.phase_margin_deg < 30:
            warnings.append(f"mode {i}: phase margin {mg.phase_margin_deg:.1f} deg (< 30)")
    sections.append(_Section(
        "Stability margins", "margins",
        "Per mode, at og = 1: the og factors at which the loop becomes unstable, phase margin "
        "and its crossover, delay margin, modulus margin min |1 + L|."
        + ("" if marg else " The controller couples modes: no per-mode margins."),
        tables=[_table(["mode", "stable", "og low", "og high", "phase margin deg",
                        "crossover Hz", "delay margin frames", "modulus margin"], rows)]
        + ([_table(["note"], [[MARGINS_NOTE]])] if any("n/a" in r for r in rows) else [])))

    if psd_d is not None:
        ogs = np.geomspace(og_lo, og_hi, 25)
        sweeps = {"controller": og_sweep(total, psd_d, loop, nv, ogs),
                  "best integrator": og_sweep(integ, psd_d, loop, nv, ogs)}
        sections.append(_Section(
            "Robustness to optical-gain mismatch", "og",
            f"Residual variance over the og-aware bound for true og from {og_lo:g} to "
            f"{og_hi:g} (x: unstable), on the telemetry's disturbance PSD.",
            [_svg(_og_figure(sweeps, shown))]))
        run = simulate(total, pol, loop, noise=np.zeros_like(pol))
        sections.append(_Section(
            "Closed-loop trace (replayed POL)", "trace",
            "The POL record played through the closed loop as the disturbance: the residual "
            "r = E p the controller would have left (noise included, as in the POL).",
            [_svg(_trace_figure(pol, run.residual, loop.fs, shown))]))
        if split:
            sa = split_analysis(controller, psd_d, loop, nv, slow=ideal, fast=ideal)
            strokes = stroke_psd(controller, psd_d, loop, nv, slow=ideal, fast=ideal)
            rows = [[i, f"{sa.stroke_rms[i, 0]:.4g}", f"{sa.stroke_rms[i, 1]:.4g}"]
                    for i in range(m)]
            sections.append(_Section(
                "Split actuators: strokes", "split",
                "Rms position of the slow and fast actuators (ideal actuators) and their PSDs.",
                [_svg(_stroke_figure(psd_d.freqs, strokes, shown))],
                [_table(["mode", "slow rms", "fast rms"], rows)]))
        replay = replay_variance(total, pol, loop, nv)
        exact = residual_variance(total, psd_d, loop, nv)
        bound = minimum_variance(psd_d, loop, nv)
        integ_var = residual_variance(integ, psd_d, loop, nv)
        rows, texts = [], []
        for i in range(m):
            row = [rms_text(replay[i]), rms_text(exact[i]), rms_text(bound[i]),
                   ratio_text(replay[i], bound[i]), ratio_text(exact[i], bound[i]),
                   rms_text(integ_var[i])]
            rows.append([i, *row])
            texts += row
            ratios = [a / bound[i] for a in (replay[i], exact[i])
                      if np.isfinite(a) and a > 0 and np.isfinite(bound[i]) and bound[i] > 0]
            if ratios and min(ratios) > BOUND_WARNING:
                warnings.append(f"mode {i}: the residual variance is {min(ratios):.2f} x the "
                                "minimum-variance bound")
            if not (np.isfinite(replay[i]) and replay[i] > 0):
                warnings.append(f"mode {i}: the replayed variance is not > 0 once the noise "
                                "share is removed: the noise variance used is larger than "
                                "the record's")
        sections.append(_Section(
            "Residual against the bound", "bound",
            "Rms residual per mode: replayed on the telemetry (no resolution limit), and on its "
            "PSD, against the minimum-variance bound of that PSD and the best integrator. The "
            "PSD route shares the Welch resolution: a narrow line's bound is overestimated. "
            "Both use the noise variance above: the replay subtracts its share of the POL, so "
            "an overestimated noise biases the replayed figure.",
            tables=[_table(["mode", "replayed rms", "PSD rms", "bound rms",
                            "replayed var / bound", "PSD var / bound", "best integrator rms"],
                           rows)]
            + ([_table(["note"], [[NOT_AVAILABLE_NOTE]])] if not_available(*texts) else [])))
    sections.append(_Section("Warnings", "warnings"))
    env = jinja2.Environment(loader=jinja2.PackageLoader("lqgdesign.report", "templates"),
                             autoescape=jinja2.select_autoescape(["html", "j2"]))
    return env.get_template(_TEMPLATE).render(
        title=title or "lqgdesign controller report", sections=sections, warnings=warnings)


def save_report(report: str, path) -> None:
    """Write an HTML report atomically (never half written).

    Parameters
    ----------
    report : str
        The page, as :func:`controller_report` returns it.
    path : str or os.PathLike
        Target file.
    """
    if not isinstance(report, str):
        raise LqgDesignError(f"report must be a str, got {type(report).__name__}")
    if Path(path).suffix.lower() != ".html":
        raise LqgDesignError(f"path {str(path)!r} must end in .html")
    atomic_write(path, lambda f: f.write(report.encode("utf-8")))


# ------------------------------------------------------------------ helpers
def _margin_text(x, spec):
    """A margin formatted with ``spec``: ``inf`` for no limit, ``n/a`` for NaN (the margins
    of an unstable loop, the crossover frequency of a loop without gain crossover)."""
    x = float(x)
    if np.isnan(x):
        return "n/a"
    return "inf" if x == np.inf else format(x, spec)


def _header_provenance(header, m):
    """Provenance rows from a controller file's header: the design cards per mode and the
    cards of a controller written by the supervisor (``lqgdesign redesign``)."""
    if not isinstance(header, Mapping):
        raise LqgDesignError(f"header must be a mapping of a controller file's cards, got "
                             f"{type(header).__name__}")

    def cards(key):
        vals = [header.get(f"{key}{i}") for i in range(1, m + 1)]
        return None if all(x is None for x in vals) else ", ".join(
            "n/a" if x is None else str(x) for x in vals)

    rows = []
    design = [(label, cards(key)) for label, key in (("order", "ORDER"), ("horizon", "HORIZ"),
                                                     ("fudge", "FUDGE"))]
    if any(text for _, text in design):
        rows.append(("design (per mode)", "; ".join(f"{label} {text}" for label, text in design
                                                    if text)))
    if "PREVSHA" in header:
        rows.append(("replaces (SHA-256)", str(header["PREVSHA"])))
    if "GUARD" in header:
        guard = str(header["GUARD"])
        if "MARGIN" in header:
            guard += f" (margin {header['MARGIN']})"
        if "GUARDLO" in header and "GUARDHI" in header:
            guard += f"; stable over og ({header['GUARDLO']}, {header['GUARDHI']})"
        rows.append(("supervisor's guard", guard))
    scores = cards("SCORE")
    if scores:
        rows.append(("held-out score per mode", scores))
    if "S0FRAME" in header:
        rows.append(("initial state S0", f"for frame {header['S0FRAME']} of the telemetry "
                                         "(the frame after its last one)"))
    return rows


def _designs(design, m):
    """(label, Design) of every search: one per LQG mode of a HybridDesign, one joint search
    for a Design."""
    if design is None:
        return []
    if hasattr(design, "designs"):
        return [(f"mode {i}", d) for i, d in zip(design.lqg_modes, design.designs, strict=True)]
    return [("all modes (one model)" if m > 1 else "mode 0", design)]


def _mode_models(design, m):
    """Mode -> (POL model, its column) for the modes a design identified."""
    if design is None:
        return {}
    if hasattr(design, "designs"):
        return {i: (d.pol_model, 0) for i, d in zip(design.lqg_modes, design.designs,
                                                    strict=True)}
    return {i: (design.pol_model, i) for i in range(m)}


def _floor_warnings(psd_pol, nv, fs):
    """A POL floor that is not flat, or a noise estimate above its lowest stretch: the noise
    estimate is then dominated by the disturbance (the skirts of vibration lines)."""
    f, S = psd_pol.freqs, psd_pol.values
    bands = np.linspace(fs / 4, fs / 2, 9)
    out = []
    for i in range(S.shape[1]):
        med = np.array([np.median(S[(f >= a) & (f < b), i])
                        for a, b in zip(bands[:-1], bands[1:], strict=True)])
        lowest = med.min() * fs / 2
        if nv[i] > FLOOR_WARNING * lowest or med.max() > FLOOR_WARNING * med.min():
            out.append(f"mode {i}: the noise estimate ({nv[i]:.3g}) is dominated by the "
                       f"vibration floor: the POL floor between fs/4 and fs/2 varies by "
                       f"{med.max() / med.min():.1f} x (a white noise is flat), so the true "
                       "noise is probably lower and the filter more cautious than needed")
    return out


def _table(header, rows):
    return {"header": [str(h) for h in header], "rows": [[str(c) for c in r] for r in rows]}


def _svg(fig: Figure) -> str:
    """The figure as an inline ``<svg>`` element (XML prolog and DOCTYPE removed)."""
    buf = io.StringIO()
    fig.savefig(buf, format="svg")
    text = buf.getvalue()
    return text[text.index("<svg"):]


def _grid(n, *, width=11.0, height=3.0):
    cols = 2 if n > 1 else 1
    rows = -(-n // cols)
    fig = Figure(figsize=(width, height * rows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False).ravel())
    for ax in axes[n:]:
        ax.set_visible(False)
    return fig, axes


def _model_figure(psd_pol, design, nv, fs, shown):
    fig, axes = _grid(len(shown))
    f = psd_pol.freqs[1:]
    models = _mode_models(design, psd_pol.values.shape[1])
    for ax, i in zip(axes, shown, strict=False):
        ax.loglog(f, psd_pol.values[1:, i], color="0.5", lw=0.8, label="POL (Welch)")
        if i in models:
            model, col = models[i]
            ax.loglog(f, model.psd(f)[:, col], color="C0", label="identified model")
        ax.axhline(2 * nv[i] / fs, color="C3", ls=":", label="noise level")
        ax.set(title=f"mode {i}", xlabel="frequency [Hz]", ylabel="PSD [units$^2$/Hz]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    return fig


def _search_figure(searches):
    fig, axes = _grid(min(len(searches), REPORT_MODES))
    for ax, (label, d) in zip(axes, searches, strict=False):
        cand = d.candidates
        ok = np.isfinite(cand["score"])
        rel = np.log10(cand["score"][ok] / np.min(cand["score"][ok]))
        sc = ax.scatter(cand["fudge"][ok], cand["order"][ok], c=rel, cmap="viridis_r", s=18)
        ax.scatter([d.fudge], [d.order], s=120, facecolors="none", edgecolors="r")
        ax.set(xscale="log", title=f"{label}: order {d.order}, fudge {d.fudge:.3g}",
               xlabel="fudge factor", ylabel="order")
        fig.colorbar(sc, ax=ax, label="log10(score / best)")
    return fig


def _transfer_figure(ctrl, integ, loop, shown):
    fig, axes = _grid(len(shown))
    f = np.geomspace(loop.fs / 5e3, loop.fs / 2, 800)
    E, N = _diag(rejection(ctrl, loop, f)), _diag(noise_transfer(ctrl, loop, f))
    Ei = None if integ is None else _diag(rejection(integ, loop, f))
    for ax, i in zip(axes, shown, strict=False):
        ax.loglog(f, np.abs(E[:, i]), color="C0", label="|E| controller")
        ax.loglog(f, np.abs(N[:, i]), color="C1", label="|N| controller")
        if Ei is not None:
            ax.loglog(f, np.abs(Ei[:, i]), color="C0", ls="--", lw=0.9,
                      label="|E| best integrator")
        ax.axhline(1.0, color="k", lw=0.6, ls=":")
        ax.set(title=f"mode {i}", xlabel="frequency [Hz]", ylabel="gain")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    return fig


def _diag(H):
    """The diagonal (per-mode) responses of a (n_freqs,), (n_freqs, m) or (n_freqs, m, m) array."""
    H = np.asarray(H)
    if H.ndim == 1:
        return H[:, None]
    if H.ndim == 3:
        return np.diagonal(H, axis1=1, axis2=2)
    return H


def _psd_figure(ctrl, integ, psd_d, loop, nv, shown):
    fig, axes = _grid(len(shown))
    f = psd_d.freqs[1:]
    res = residual_psd(ctrl, psd_d, loop, nv)[1:]
    res_i = residual_psd(integ, psd_d, loop, nv)[1:]
    for ax, i in zip(axes, shown, strict=False):
        ax.loglog(f, psd_d.values[1:, i], color="0.5", label="open loop (POL minus noise)")
        ax.loglog(f, res_i[:, i], color="C1", lw=0.9, label="residual, best integrator")
        ax.loglog(f, res[:, i], color="C0", label="residual, controller")
        ax.set(title=f"mode {i}", xlabel="frequency [Hz]", ylabel="PSD [units$^2$/Hz]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    return fig


def _og_figure(sweeps, shown):
    fig, axes = _grid(len(shown))
    for ax, i in zip(axes, shown, strict=False):
        for k, (label, sw) in enumerate(sweeps.items()):
            stable = sw.stable
            ratio = np.where(stable, sw.ratio[:, i], np.nan)
            ax.loglog(sw.og, ratio, marker=".", color=f"C{k}", label=label)
            if np.any(~stable):
                ax.plot(sw.og[~stable], np.ones(int((~stable).sum())), "x", color=f"C{k}")
        ax.axhline(1.0, color="k", lw=0.6)
        ax.set(title=f"mode {i}", xlabel="true og", ylabel="variance / og-aware bound")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    return fig


def _trace_figure(pol, residual, fs, shown):
    fig, axes = _grid(len(shown))
    n = pol.shape[0]
    span = slice(max(n // 2 - int(fs), 0), min(n // 2 + int(fs), n))
    t = np.arange(n)[span] / fs
    for ax, i in zip(axes, shown, strict=False):
        ax.plot(t, pol[span, i], color="0.6", lw=0.7,
                label=f"POL (rms {np.std(pol[:, i]):.3g})")
        ax.plot(t, residual[span, i], color="C0", lw=0.8,
                label=f"residual (rms {np.std(residual[n // 10:, i]):.3g})")
        ax.set(title=f"mode {i}", xlabel="time [s]", ylabel="units")
        ax.legend(fontsize=7)
    return fig


def _stroke_figure(freqs, strokes, shown):
    fig, axes = _grid(len(shown))
    f = freqs[1:]
    for ax, i in zip(axes, shown, strict=False):
        ax.loglog(f, strokes[1:, i, 0], label="slow actuator")
        ax.loglog(f, strokes[1:, i, 1], label="fast actuator")
        ax.set(title=f"mode {i}", xlabel="frequency [Hz]", ylabel="PSD [units$^2$/Hz]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    return fig

