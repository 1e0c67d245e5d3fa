"""Closed-loop telemetry: the record, pseudo-open-loop reconstruction, PSD estimation, files.

``Telemetry(y, u, fs, delay, og_est, units)`` holds measurements and commands
recorded under the toolbox's loop convention; ``.pol()`` reconstructs the
pseudo-open-loop disturbance, ``.psd()`` estimates its Welch PSD as a
:class:`~lqgdesign.Psd`, ``.save(path)`` / ``Telemetry.load(path)`` write and read
``.fits`` or ``.npz`` files.
"""

from ._container import (
    PLAIN_SUFFIXES,
    Telemetry,
    load_plain_telemetry,
    load_telemetry,
    save_telemetry,
)
from ._io import FORMAT_NAME, FORMAT_VERSION, SUFFIXES
from ._spectra import DEFAULT_RESOLUTION, default_nperseg, welch_psd

__all__ = ["DEFAULT_RESOLUTION", "FORMAT_NAME", "FORMAT_VERSION", "PLAIN_SUFFIXES", "SUFFIXES",
           "Telemetry", "default_nperseg", "load_plain_telemetry", "load_telemetry",
           "save_telemetry", "welch_psd"]
