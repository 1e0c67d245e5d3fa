"""What every identification function returns: a result holding the model and its diagnostics."""

from __future__ import annotations

from dataclasses import dataclass

from ..models import DisturbanceModel

__all__ = ["IdentificationResult"]


@dataclass(frozen=True, eq=False)
class IdentificationResult:
    """Base of the identification results: the ``model`` attribute and, in subclasses, the
    diagnostics.

    Every identification function of :mod:`lqgdesign.identify` (``ar``,
    ``subspace``, ``refine``, ``remove_noise``, ``select_order``) returns one,
    as statsmodels' results do; the model is always ``result.model``.

    Attributes
    ----------
    model : DisturbanceModel
        The identified (or refined, or denoised) model.
    """

    model: DisturbanceModel
