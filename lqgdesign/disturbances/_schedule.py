"""Schedules: a parameter of a disturbance (or the optical gain) as a function of time.

A schedule is piecewise linear in time through its knots ``(t_i, v_i)``, times in s
strictly increasing from ``t_0 >= 0``, and held at ``v_0`` before ``t_0`` and at ``v_n``
after ``t_n``::

    s(t) = v_0                                                   t <= t_0
    s(t) = v_i + (v_{i+1} - v_i) (t - t_i) / (t_{i+1} - t_i)     t_i <= t <= t_{i+1}
    s(t) = v_n                                                   t >= t_n

A plain number is the constant schedule. A step is a ramp over one frame or a few (the
times are strictly increasing): ``[(70.0, 0.0), (70.002, 24.0)]`` at 500 Hz switches a
line on between frames 35000 and 35001. An *event* is the start of a step or of a ramp: a
knot from which the schedule moves with a slope other than that of the segment before it
(or than the constant hold before the first knot).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _validate as v
from ..errors import LqgDesignError

__all__ = ["Schedule"]


@dataclass(frozen=True, eq=False)
class Schedule:
    """A piecewise-linear schedule of one parameter in time, held beyond its ends.

    Build one with :meth:`Schedule.of` (a number, a list of ``(t, value)`` pairs or a
    Schedule); the constructor takes the two arrays and checks them the same way.

    Parameters
    ----------
    times : (n,) array
        Knot times in s: finite, >= 0, strictly increasing, at least one (stored
        read-only).
    values : (n,) array
        Value at each knot, finite (stored read-only).

    Examples
    --------
    >>> from lqgdesign.disturbances import Schedule
    >>> gust = Schedule.of([(40.0, 1.0), (50.0, 2.0)])
    >>> print(gust(0.0), gust(45.0), gust(100.0))
    1.0 1.5 2.0
    >>> gust.events
    (40.0,)
    """

    times: np.ndarray
    values: np.ndarray

    def __post_init__(self):
        t = _array("times", self.times)
        y = _array("values", self.values)
        if t.size < 1 or t.shape != y.shape:
            raise LqgDesignError(
                f"a schedule needs at least one (t, value) knot and as many times as values, "
                f"got {t.size} times and {y.size} values")
        if t[0] < 0:
            raise LqgDesignError(f"schedule times must be >= 0 s, got {t[0]:g}")
        if np.any(np.diff(t) <= 0):
            k = int(np.argmax(np.diff(t) <= 0))
            raise LqgDesignError(
                f"schedule times must be strictly increasing, got {t[k]:g} s then "
                f"{t[k + 1]:g} s (write a step as a ramp over one frame)")
        for name, arr in (("times", t), ("values", y)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @classmethod
    def of(cls, value, *, name: str = "schedule", minimum=None, maximum=None,
           strict: bool = False) -> Schedule:
        """A Schedule from a number, a list of ``(t_seconds, value)`` pairs, or a Schedule.

        Parameters
        ----------
        value : float, sequence of (float, float), (n, 2) array or Schedule
            A constant, or the knots (times strictly increasing, >= 0, finite; values
            finite), or a schedule (returned as it is once checked).
        name : str
            The argument's name in the user's terms, for the error messages.
        minimum, maximum : float, optional
            Allowed range of the values (a piecewise-linear schedule stays within the
            range of its knots, so the knots are checked). Default: no limit.
        strict : bool
            The range is open (``minimum < value < maximum``) instead of closed.
            Default False.

        Returns
        -------
        Schedule

        Raises
        ------
        LqgDesignError
            An empty list, a knot that is not a pair of finite numbers, times not strictly
            increasing or negative, or a value outside the range; the message names
            ``name``.
        """
        if isinstance(value, Schedule):
            sched = value
        elif _is_number(value):
            x = float(value)
            if not np.isfinite(x):
                raise LqgDesignError(f"{name} must be finite, got {value!r}")
            sched = cls(np.zeros(1), np.array([x]))
        else:
            try:
                knots = np.array(value, dtype=float)
            except (TypeError, ValueError):
                raise LqgDesignError(
                    f"{name} must be a number or a list of (t_seconds, value) pairs, got "
                    f"{value!r}") from None
            if knots.ndim != 2 or knots.shape[1] != 2 or knots.shape[0] < 1:
                raise LqgDesignError(
                    f"{name} must be a number or a non-empty list of (t_seconds, value) "
                    f"pairs, got {value!r}")
            if not np.all(np.isfinite(knots)):
                raise LqgDesignError(f"{name} must have finite times and values, got {value!r}")
            try:
                sched = cls(knots[:, 0].copy(), knots[:, 1].copy())
            except LqgDesignError as err:
                raise LqgDesignError(f"{name}: {err}") from None
        sched._check_range(name, minimum, maximum, strict)
        return sched

    def __call__(self, t):
        """The schedule's value at time ``t`` (s; a float or an array, vectorised).

        Parameters
        ----------
        t : float or array_like
            Times in s, finite (before the first knot and after the last the end values
            hold).

        Returns
        -------
        float or array
            A float for a scalar ``t``, else an array of ``t``'s shape.
        """
        tt = np.asarray(t, dtype=float)
        if not np.all(np.isfinite(tt)):
            raise LqgDesignError(f"t must be finite times in s, got {t!r}")
        out = np.interp(tt, self.times, self.values)
        return float(out) if out.ndim == 0 else out

    @property
    def is_constant(self) -> bool:
        """True when the value never changes (every knot has the same value)."""
        return bool(np.all(self.values == self.values[0]))

    @property
    def events(self) -> tuple:
        """Times (s, increasing) where a step or a ramp starts: the knots after which the
        slope changes to a non-zero value."""
        slopes = np.diff(self.values) / np.diff(self.times)
        out, before = [], 0.0
        for k, slope in enumerate(slopes):
            if slope != 0 and not np.isclose(slope, before, rtol=1e-12, atol=0):
                out.append(float(self.times[k]))
            before = slope
        return tuple(out)

    @property
    def minimum(self) -> float:
        """The smallest value the schedule takes (that of a knot)."""
        return float(np.min(self.values))

    @property
    def maximum(self) -> float:
        """The largest value the schedule takes (that of a knot)."""
        return float(np.max(self.values))

    def sample(self, n_steps, *, fs) -> np.ndarray:
        """The value at every frame ``k = 0 .. n_steps - 1``, at the frame's time ``k / fs``.

        Parameters
        ----------
        n_steps : int
            Number of frames (>= 1).
        fs : float
            Frame rate in Hz (finite, > 0).

        Returns
        -------
        (n_steps,) array
        """
        n_steps = v.integer("n_steps", n_steps, minimum=1)
        fs = v.positive("fs", fs)
        return np.interp(np.arange(n_steps) / fs, self.times, self.values)

    def _check_range(self, name, minimum, maximum, strict) -> None:
        lo, hi = self.minimum, self.maximum
        bad_lo = minimum is not None and (lo <= minimum if strict else lo < minimum)
        bad_hi = maximum is not None and (hi >= maximum if strict else hi > maximum)
        if bad_lo or bad_hi:
            left, right = ("(", ")") if strict else ("[", "]")
            rng = (f"{left}{'-inf' if minimum is None else f'{minimum:g}'}, "
                   f"{'inf' if maximum is None else f'{maximum:g}'}{right}")
            bad = lo if bad_lo else hi
            raise LqgDesignError(f"{name} must stay in {rng} at every time, got {bad:g}")


def _is_number(value) -> bool:
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_))


def _array(name, value) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise LqgDesignError(f"schedule {name} must be real numbers, got {value!r}") from None
    if not np.all(np.isfinite(arr)):
        raise LqgDesignError(f"schedule {name} must be finite, got {value!r}")
    return arr
