"""Checks of user-given values, each raising a :class:`ValidationError` that names the key.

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
torchrl_pc.validation.ValidationError: loss.gamma=1.0: must be in [0.0, 1.0)
>>> check_choice("loss.target_update", "sof", ("soft", "hard"))
Traceback (most recent call last):
...
torchrl_pc.validation.ValidationError: loss.target_update='sof': choose one of ('soft', 'hard')
>>> check_bounds("plant.u_bounds", [5, 1])  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
torchrl_pc.validation.ValidationError: plant.u_bounds=[5, 1]: low must be below high in...
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
from collections.abc import Iterator

__all__ = [
    "ValidationError",
    "bad_input_exits",
    "check_range",
    "check_int",
    "check_choice",
    "check_hidden",
    "check_bounds",
    "check_coefficients",
    "check_matrix",
    "check_frames_per_batch",
    "check_target_update",
    "check_memory_fits",
]


class ValidationError(ValueError):
    """Bad input, named by the project's own checks: the key or value and what is allowed.

    Every ``ValueError`` the package raises about what it was given is one (so ``except
    ValueError`` still catches it). The recipes print it as one line and exit with
    status 2; any other exception keeps its traceback.
    """


@contextlib.contextmanager
def bad_input_exits() -> Iterator[None]:
    """A command's body (the recipes, ``torchrl-pc``): bad input (:class:`ValidationError`)
    prints one line, ``error: <key>=<value>: <what is allowed>``, on stderr and exits with
    status 2, without a traceback; ``HYDRA_FULL_ERROR=1`` raises it as it is, with its
    traceback. Any other exception keeps its traceback (hydra's report)."""
    try:
        yield
    except ValidationError as e:
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        print(f"error: {e}", file=sys.stderr, flush=True)
        raise SystemExit(2) from None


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
        raise ValidationError(f"{key}={value!r}: must be a number")
    lo = "(" if low_open else "["
    hi = ")" if high_open else "]"
    allowed = f"{lo}{'-inf' if low is None else low}, {'inf' if high is None else high}{hi}"
    ok = math.isfinite(value)
    if ok and low is not None:
        ok = value > low if low_open else value >= low
    if ok and high is not None:
        ok = value < high if high_open else value <= high
    if not ok:
        raise ValidationError(f"{key}={value!r}: must be in {allowed}")


def check_int(key: str, value, *, low: int = 0) -> None:
    """``value`` is an integer ``>= low``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValidationError(f"{key}={value!r}: must be an integer >= {low}")


def check_choice(key: str, value, choices) -> None:
    """``value`` is one of ``choices``."""
    if value not in choices:
        raise ValidationError(f"{key}={value!r}: choose one of {tuple(choices)}")


def check_hidden(key: str, value) -> None:
    """A list of hidden layer widths: at least one, each an integer >= 1."""
    if not value or any(isinstance(w, bool) or not isinstance(w, int) or w < 1 for w in value):
        raise ValidationError(f"{key}={value!r}: must be a non-empty list of integers >= 1")


def _is_number(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float))


def _check_finite(key: str, value, entries, form: str) -> None:
    """Every one of ``entries`` (taken from ``value``) a finite number, else name it."""
    for v in entries:
        if not _is_number(v) or not math.isfinite(v):
            raise ValidationError(f"{key}={value!r}: {v!r} is not a finite number; {form}")


def check_bounds(key: str, value) -> None:
    """A box ``[low, high]``: two finite numbers, or two equally long lists of them (one per
    channel; a number is broadcast), with ``low < high`` in every channel."""
    form = "must be [low, high]: two numbers, or two lists with one number per channel"
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ValidationError(f"{key}={value!r}: {form}")
    sides = []
    for side in value:
        entries = list(side) if isinstance(side, (list, tuple)) else [side]
        if not entries:
            raise ValidationError(f"{key}={value!r}: {form}")
        _check_finite(key, value, entries, form)
        sides.append(entries)
    low, high = sides
    if len(low) != len(high) and 1 not in (len(low), len(high)):
        raise ValidationError(
            f"{key}={value!r}: low and high have {len(low)} and {len(high)} entries"
        )
    n = max(len(low), len(high))
    low, high = (s * n if len(s) == 1 else s for s in (low, high))
    if any(lo >= hi for lo, hi in zip(low, high, strict=True)):
        raise ValidationError(f"{key}={value!r}: low must be below high in every channel")


def check_coefficients(key: str, value, *, denominator: bool = False) -> None:
    """Transfer function coefficients: a non-empty list of finite numbers, highest power
    first, or nested lists of them (MIMO ``[n_y][n_u][coeffs]``); a denominator must not
    be all zeros."""
    form = "coefficients, highest power first (MIMO: nested [n_y][n_u][coeffs])"
    if _is_number(value):
        value_list = [value]
    elif isinstance(value, (list, tuple)) and value:
        value_list = list(value)
    else:
        raise ValidationError(f"{key}={value!r}: must be a non-empty list of {form}")
    if all(isinstance(v, (list, tuple)) for v in value_list):
        for v in value_list:
            check_coefficients(key, v, denominator=denominator)
        return
    _check_finite(key, value, value_list, f"must be {form}")
    if denominator and not any(value_list):
        raise ValidationError(f"{key}={value!r}: a denominator cannot be all zeros")


def check_matrix(key: str, value) -> list[list[float]]:
    """A matrix as rows: a non-empty list of equally long, non-empty lists of finite
    numbers (one number is a 1 x 1 matrix, a flat list one row); returns it as rows."""
    form = "must be a matrix: a list of rows, each a list of finite numbers"
    rows = [[value]] if _is_number(value) else value
    if not isinstance(rows, (list, tuple)) or not rows:
        raise ValidationError(f"{key}={value!r}: {form}")
    if all(_is_number(v) for v in rows):
        rows = [list(rows)]
    if not all(isinstance(r, (list, tuple)) and r for r in rows):
        raise ValidationError(f"{key}={value!r}: {form}")
    _check_finite(key, value, [v for r in rows for v in r], form)
    if len({len(r) for r in rows}) != 1:
        raise ValidationError(f"{key}={value!r}: its rows have {[len(r) for r in rows]} entries")
    return [list(r) for r in rows]


def check_frames_per_batch(frames_per_batch: int, num_envs: int) -> None:
    """A collector's batch holds the same number of steps of every plant: ``frames_per_batch``
    is a multiple of ``num_envs``."""
    if frames_per_batch % num_envs:
        raise ValidationError(
            f"collector.frames_per_batch={frames_per_batch}: must be a multiple of "
            f"env.num_envs={num_envs} (every plant steps the same number of times)"
        )


def check_target_update(kind: str, tau: float, hard_every: int) -> None:
    """The target networks' update: ``soft`` with ``tau`` in ``(0, 1]`` or ``hard`` every
    ``hard_every >= 1`` updates (the ``loss`` section's keys)."""
    check_choice("loss.target_update", kind, ("soft", "hard"))
    check_range("loss.tau", tau, low=0.0, high=1.0, low_open=True)
    check_int("loss.hard_every", hard_every, low=1)


def check_memory_fits(memory: str, *, loss_implementation: str, collector_trim: bool) -> None:
    """A policy with memory (``agent.memory`` other than ``none``) trains from the replayed
    state through ``loss.implementation=direct`` only, and collects without the trim (which
    wraps a stateless actor)."""
    if memory == "none":
        return
    if loss_implementation != "direct":
        raise ValidationError(
            f"loss.implementation={loss_implementation} with agent.memory={memory}: the "
            "recurrent actor trains from the replayed state through loss.implementation=direct "
            "only (torchrl's DDPGLoss would write its own successor state over the stored one)"
        )
    if collector_trim:
        raise ValidationError(
            f"collector.trim=true with agent.memory={memory}: the collecting trim wraps a "
            "stateless actor; set collector.trim=false (the deployed controller is still "
            "judged inside its trim, eval.trim_gain)"
        )
