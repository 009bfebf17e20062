"""Solve tracking: when the criterion first held, how often it held after, what is kept.

:class:`SolveTracker` sees every evaluation's verdict and metrics and decides, in
one place, whether this is the first solve (the run then lowers its learning
rates and may cap exploration) and whether the evaluated actor becomes the kept
(exported) policy:

- ``keep="last_solved"``: every solved evaluation replaces the kept policy;
- ``keep="best_solved"``: a solved evaluation replaces it when its IAE is lower;
- before any solve, the evaluation with the largest settled fraction (then the
  lowest IAE) is kept, so a run that never solves still exports its best policy.

Examples
--------
>>> t = SolveTracker(keep="best_solved")
>>> t.observe(solved=False, settled_fraction=0.5, iae=9.0, frames=1024, updates=8, wall_s=1.0)
Verdict(first_solve=False, keep=True)
>>> t.observe(solved=True, settled_fraction=1.0, iae=3.0, frames=2048, updates=16, wall_s=2.0)
Verdict(first_solve=True, keep=True)
>>> t.observe(solved=True, settled_fraction=1.0, iae=4.0, frames=3072, updates=24, wall_s=3.0)
Verdict(first_solve=False, keep=False)
>>> t.first_frames, t.kept, t.stability
(2048, {'frames': 2048, 'solved': True, 'iae': 3.0}, 1.0)
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import NamedTuple

__all__ = ["SolveTracker", "Verdict"]


class Verdict(NamedTuple):
    """What an evaluation means for the run."""

    first_solve: bool
    """The criterion held for the first time."""
    keep: bool
    """The evaluated actor becomes the exported policy."""


@dataclass
class SolveTracker:
    """The solve history of a run (checkpointed with :meth:`state_dict`)."""

    keep: str = "last_solved"
    first_frames: int | None = None
    first_wall_s: float | None = None
    first_updates: int | None = None
    evals_after_solve: int = 0
    solved_after_solve: int = 0
    kept: dict | None = None
    """``{"frames", "solved", "iae"}`` of the evaluation whose actor is exported."""
    best_unsolved: list | None = None
    """``[settled_fraction, -iae]`` of the best evaluation before any solve."""

    @property
    def solved(self) -> bool:
        return self.first_frames is not None

    @property
    def stability(self) -> float | None:
        """Fraction of the evaluations after the first solve that were solved."""
        n = self.evals_after_solve
        return self.solved_after_solve / n if n else None

    def observe(
        self,
        *,
        solved: bool,
        settled_fraction: float,
        iae: float,
        frames: int,
        updates: int,
        wall_s: float,
    ) -> Verdict:
        """Record one evaluation; say whether it is the first solve and whether to keep it."""
        first = solved and not self.solved
        if first:
            self.first_frames, self.first_wall_s, self.first_updates = frames, wall_s, updates
        elif self.solved:
            self.evals_after_solve += 1
            self.solved_after_solve += int(solved)
        kept = self.kept
        if solved:
            keep = (
                self.keep == "last_solved"
                or kept is None
                or not kept["solved"]
                or iae < kept.get("iae", math.inf)
            )
        else:
            key = [settled_fraction, -iae]
            keep = kept is None or (not kept["solved"] and key > self.best_unsolved)
            if keep:
                self.best_unsolved = key
        if keep:
            self.kept = {"frames": frames, "solved": solved, "iae": iae}
        return Verdict(first, keep)

    def state_dict(self) -> dict:
        return dataclasses.asdict(self)

    def load_state_dict(self, state: dict) -> None:
        for k, v in state.items():
            setattr(self, k, v)
