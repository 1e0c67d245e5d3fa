"""Schedules: piecewise-linear interpolation held beyond the ends, events, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from lqgdesign.disturbances import Schedule
from lqgdesign.errors import LqgDesignError

KNOTS = [(2.0, 1.0), (5.0, 3.0), (6.0, 3.0), (9.0, -1.0), (9.5, 0.5)]


def test_interpolation_matches_numpy_interp_and_holds_beyond_the_ends():
    s = Schedule.of(KNOTS)
    t = np.concatenate([np.random.default_rng(0).uniform(-5, 20, 500), [0.0, 2.0, 9.5, 30.0]])
    times, values = np.array(KNOTS).T
    # np.interp is an independent implementation of the same piecewise-linear rule
    np.testing.assert_array_equal(s(t), np.interp(t, times, values))
    assert s(-1.0) == 1.0 and s(100.0) == 0.5          # held at the end values
    assert s(3.5) == pytest.approx(2.0, abs=1e-15)      # halfway up the first ramp
    assert isinstance(s(3.0), float) and s(t.reshape(-1, 4)).shape == (t.size // 4, 4)


def test_frame_samples_are_the_schedule_at_k_over_fs():
    s = Schedule.of(KNOTS)
    np.testing.assert_array_equal(s.sample(6000, fs=500.0), s(np.arange(6000) / 500.0))


def test_a_number_is_a_constant_schedule():
    s = Schedule.of(2.5)
    assert s.is_constant and s.events == ()
    np.testing.assert_array_equal(s(np.array([0.0, 1e3])), [2.5, 2.5])
    assert Schedule.of(np.float32(2.0))(7.0) == 2.0
    assert Schedule.of(s) is s
    assert Schedule.of([(0.0, 1.0), (10.0, 1.0)]).is_constant


def test_events_are_the_starts_of_steps_and_ramps():
    # ramp starts at 2 (from the hold), ends at 5 (flat: no event), restarts at 6 with a new
    # slope, changes slope at 9: events 2, 6, 9
    assert Schedule.of(KNOTS).events == (2.0, 6.0, 9.0)
    # collinear knots continue the same ramp: one event
    assert Schedule.of([(1.0, 0.0), (2.0, 1.0), (3.0, 2.0)]).events == (1.0,)
    # a step written as a one-frame ramp at 500 Hz
    step = Schedule.of([(70.0, 0.0), (70.002, 24.0)])
    assert step.events == (70.0,)
    k = np.arange(34995, 35005)
    on = step.sample(35005, fs=500.0)[k] > 0
    assert k[on][0] == 35001                            # frame 35001 is the first one on


@pytest.mark.parametrize(("value", "match"), [
    ([], "non-empty list"),
    ([(1.0, 2.0), (1.0, 3.0)], "strictly increasing"),
    ([(2.0, 2.0), (1.0, 3.0)], "strictly increasing"),
    ([(-1.0, 2.0)], ">= 0 s"),
    ([(0.0, np.nan)], "finite"),
    ([(np.inf, 1.0)], "finite"),
    (np.nan, "finite"),
    ([(0.0, 1.0, 2.0)], "pairs"),
    ("fast", "pairs"),
    ([("a", 1.0)], "pairs"),
    (True, "pairs"),
])
def test_bad_schedules_are_refused_by_name(value, match):
    with pytest.raises(LqgDesignError, match=match) as err:
        Schedule.of(value, name="rms_tip")
    assert "rms_tip" in str(err.value) and "\n" not in str(err.value)


def test_values_outside_the_range_are_refused_by_name():
    with pytest.raises(LqgDesignError, match=r"rms_tip must stay in \[0, inf\].*-0.5"):
        Schedule.of([(0.0, 1.0), (3.0, -0.5)], name="rms_tip", minimum=0.0)
    with pytest.raises(LqgDesignError, match=r"damping must stay in \(0, 1\)"):
        Schedule.of([(0.0, 0.5), (3.0, 1.0)], name="damping", minimum=0.0, maximum=1.0,
                    strict=True)
    assert Schedule.of([(0.0, 0.0), (1.0, 2.0)], name="rms", minimum=0.0).minimum == 0.0


def test_a_schedule_is_read_only_and_refuses_non_finite_times():
    s = Schedule.of(KNOTS)
    with pytest.raises(ValueError):
        s.times[0] = 3.0
    with pytest.raises(LqgDesignError, match="t must be finite"):
        s(np.nan)
