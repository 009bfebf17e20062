"""``history.csv``: one row per collected batch, streamed to disk as the run goes.

Only the row being filled stays in memory (a long run's memory does not grow with
its history). A row is opened by the collection, completed by the update and the
evaluation of the same batch, and appended to the file when the next one opens or
at a checkpoint. A checkpoint records how many rows the file holds; resuming cuts
the file back to that many rows (rows a stopped run wrote after its last checkpoint
are not part of the resumed run) and appends from there.

Examples
--------
>>> import tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "history.csv"
>>> h = History(path)
>>> h.open_row(frames=256, updates=0)
>>> h.update(updates=32, loss_value=0.5)
>>> h.open_row(frames=512, updates=32)
>>> h.flush()
>>> h.rows_written, [r["updates"] for r in read_history(path)]
(2, ['32', '32'])
"""

from __future__ import annotations

import csv
from pathlib import Path
from torchrl_pc.validation import ValidationError

__all__ = ["History", "HISTORY_COLUMNS", "read_history"]

#: The columns of ``history.csv``.
HISTORY_COLUMNS = (
    "frames",
    "updates",
    "wall_s",
    "train_reward",
    "sigma",
    "loss_value",
    "loss_actor",
    "eval_solved",
    "eval_settled_fraction",
    "eval_mean_iae",
    "eval_mean_settling_step",
    "eval_mean_final_error",
)


def read_history(path: str | Path) -> list[dict]:
    """The rows of a ``history.csv`` (values as strings, empty where not measured)."""
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


class History:
    """Append-only ``history.csv`` with one pending row (see the module docstring)."""

    def __init__(self, path: str | Path, *, resume_rows: int | None = None):
        """A new history, or (``resume_rows``) the first rows of the one at ``path``, the
        history of the run being resumed."""
        self.path = Path(path)
        self.pending: dict | None = None
        if resume_rows is None:
            self._rewrite([])
            self.rows_written = 0
        else:
            rows = read_history(self.path)[:resume_rows] if self.path.exists() else []
            if len(rows) != resume_rows:
                raise ValidationError(
                    f"{self.path} holds {len(rows)} rows, its checkpoint {resume_rows}: "
                    "the run directory was changed after its checkpoint"
                )
            self._rewrite(rows)
            self.rows_written = resume_rows

    @property
    def last(self) -> dict | None:
        """The row being filled (None before the first batch)."""
        return self.pending

    def open_row(self, **values) -> None:
        """Append the pending row to the file and start a new one."""
        self.flush()
        self.pending = dict(values)

    def update(self, **values) -> None:
        """Add columns to the pending row."""
        if self.pending is not None:
            self.pending.update(values)

    def flush(self) -> None:
        """Append the pending row (if any) to the file."""
        if self.pending is None:
            return
        with open(self.path, "a", newline="") as f:
            csv.DictWriter(f, fieldnames=HISTORY_COLUMNS, extrasaction="ignore").writerow(
                self.pending
            )
        self.pending = None
        self.rows_written += 1

    def _rewrite(self, rows: list[dict]) -> None:
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=HISTORY_COLUMNS, extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)
        tmp.replace(self.path)
