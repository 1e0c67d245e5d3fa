"""Figures (matplotlib ``Figure`` objects built without pyplot, safe with any backend), the
HTML report of a controller and the report of a supervised run."""

from ._html import REPORT_MODES, REPORT_OG_RANGE, controller_report, save_report
from ._loop_figures import rejection_and_psd_figure
from ._og_figures import og_sweep_figure
from ._psd_figures import cumulative_psds, micado_psd_figure, psd_comparison_figure
from ._save import save_csv, save_figure
from ._supervised import (
    SupervisedSummary,
    supervised_figure,
    supervised_report,
    supervised_summary,
)

__all__ = [
    "REPORT_MODES", "REPORT_OG_RANGE", "SupervisedSummary", "controller_report",
    "cumulative_psds", "micado_psd_figure", "og_sweep_figure", "psd_comparison_figure",
    "rejection_and_psd_figure", "save_csv", "save_figure", "save_report",
    "supervised_figure", "supervised_report", "supervised_summary",
]
