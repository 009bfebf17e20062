"""Checks of user-given values, each raising a ``ValueError`` that names the key.

Every check takes the key as the user wrote it (``"env.num_envs"``, not the
internal name), the value, and says what is allowed. The typed config
(:mod:`torchrl_pc.training.config`) and the agent settings use them, so a bad
value fails once, at the boundary, before any work starts.

Examples
--------
>>> check_range("loss.gamma", 0.9, low=0.0, high=1.0, high_open=True)
>>> check_range("loss.gamma", 1.0, low=0.0, high=1.0, high_open=True)
Traceback (most recent call last):
...
ValueError: loss.gamma=1.0: must be in [0.0, 1.0)
>>> check_choice("loss.target_update", "sof", ("soft", "hard"))
Traceback (most recent call last):
...
ValueError: loss.target_update='sof': choose one of ('soft', 'hard')
"""

from __future__ import annotations

import math

__all__ = ["check_range", "check_int", "check_choice", "check_hidden"]


def check_range(
    key: str,
    value,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
) -> None:
    """``value`` is a finite real number in the interval ``low..high``.

    ``low_open`` / ``high_open`` exclude the end points; ``None`` leaves a side open.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{key}={value!r}: must be a number")
    lo = "(" if low_open else "["
    hi = ")" if high_open else "]"
    allowed = f"{lo}{'-inf' if low is None else low}, {'inf' if high is None else high}{hi}"
    ok = math.isfinite(value)
    if ok and low is not None:
        ok = value > low if low_open else value >= low
    if ok and high is not None:
        ok = value < high if high_open else value <= high
    if not ok:
        raise ValueError(f"{key}={value!r}: must be in {allowed}")


def check_int(key: str, value, *, low: int = 0) -> None:
    """``value`` is an integer ``>= low``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{key}={value!r}: must be an integer >= {low}")


def check_choice(key: str, value, choices) -> None:
    """``value`` is one of ``choices``."""
    if value not in choices:
        raise ValueError(f"{key}={value!r}: choose one of {tuple(choices)}")


def check_hidden(key: str, value) -> None:
    """A list of hidden layer widths: at least one, each an integer >= 1."""
    if not value or any(isinstance(w, bool) or not isinstance(w, int) or w < 1 for w in value):
        raise ValueError(f"{key}={value!r}: must be a non-empty list of integers >= 1")
