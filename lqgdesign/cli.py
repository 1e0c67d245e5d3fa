"""Command line: ``lqgdesign demo``."""

from __future__ import annotations

import argparse
import sys

import numpy as np


def demo(output: str) -> int:
    """Integrator vs LQG vs bound on the embedded default example; writes a figure."""
    from .analysis import minimum_variance, residual_variance
    from .controllers import integrator, lqg
    from .examples import tiptilt_example
    from .report.loop_figures import rejection_and_psd_figure
    from .tune.gain import best_integrator_gain

    model, loop, noise_var = tiptilt_example()
    gain = best_integrator_gain(model, loop, noise_var)
    ctrl_int = integrator(gain, fs=loop.fs)
    ctrl_lqg = lqg(model, loop, noise_var)
    rows = [
        ("open loop (no correction)", float(np.sqrt(model.variance()[0]))),
        (f"best integrator (gain {gain[0]:.3f})",
         float(np.sqrt(residual_variance(ctrl_int, model, loop, noise_var)[0]))),
        ("LQG on the true model", float(np.sqrt(residual_variance(ctrl_lqg, model, loop,
                                                                  noise_var)[0]))),
        ("minimum-variance bound", float(np.sqrt(minimum_variance(model, loop, noise_var)[0]))),
    ]
    print(f"lqgdesign demo: one mode at {loop.fs:g} Hz, delay {loop.delay} frames, "
          f"noise variance {noise_var:g} mas^2")
    print(f"{'controller':<34}{'residual rms [mas]':>20}")
    for label, rms in rows:
        print(f"{label:<34}{rms:>20.3f}")
    fig = rejection_and_psd_figure({f"integrator g={gain[0]:.3f}": ctrl_int, "LQG": ctrl_lqg},
                                   model, loop, noise_var)
    fig.savefig(output, dpi=120)
    print(f"figure written to {output}")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="lqgdesign", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p_demo = sub.add_parser("demo", help="integrator vs LQG vs bound on the default example")
    p_demo.add_argument("--output", default="lqgdesign_demo.png", help="figure file to write")
    args = parser.parse_args(argv)
    if args.command == "demo":
        return demo(args.output)
    return 2  # pragma: no cover - argparse rejects unknown commands


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
