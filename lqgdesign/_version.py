"""The installed version of the package (private): one lookup for the package, the controller
files and the reports."""

from __future__ import annotations

import importlib.metadata

__all__ = ["VERSION"]

try:
    VERSION = importlib.metadata.version("lqgdesign")
except importlib.metadata.PackageNotFoundError:     # a source tree on sys.path, not installed
    VERSION = "0+unknown"
