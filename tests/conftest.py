"""Shared fixtures: the independent reference values of the loop convention."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import lqgdesign as lq

REFERENCE = Path(__file__).parent / "data" / "reference_loop_cases.json"


@pytest.fixture(scope="session")
def reference():
    with open(REFERENCE) as fh:
        return json.load(fh)


def reference_model(case) -> lq.DisturbanceModel:
    return lq.DisturbanceModel(*(np.array(case["model"][k]) for k in "ABCD"), fs=case["fs"])
