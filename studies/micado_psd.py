"""Draw the MICADO disturbance PSDs: atmospheric tilt, plus windshake, plus vibrations.

Usage: ``python studies/micado_psd.py [--output DIR] [--equivalent-layer] [--quick]``:
writes ``micado_psd.png`` to DIR (default: here) and prints the rms of each cumulative
curve. The study is quick already: ``--quick`` is accepted so that every study takes the
same options.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from lqgdesign import scenarios
from lqgdesign.report import cumulative_psds, micado_psd_figure, save_figure


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", default=".", help="folder for the PNG")
    parser.add_argument("--quick", action="store_true", help="(no effect: already quick)")
    parser.add_argument("--equivalent-layer", action="store_true",
                        help="one layer at 9.79 m/s instead of the ESO 35-layer profile")
    args = parser.parse_args(argv)
    sc = scenarios.micado("atm+windshake+vibrations", duration=10.0, seed=0,
                          equivalent_layer=args.equivalent_layer)
    for label, p in cumulative_psds(sc.psds).items():
        rms = np.sqrt(p.variance())
        print(f"{label:20s} tip {rms[0]:8.2f} mas rms   tilt {rms[1]:8.2f} mas rms")
    fig = micado_psd_figure(sc)
    os.makedirs(args.output, exist_ok=True)
    out = os.path.abspath(os.path.join(args.output, "micado_psd.png"))
    save_figure(fig, out, dpi=120)  # atomic: never a half-written image
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
