"""The execution log written as the run goes (``execute(..., recorder=LiveLog(path))``): one CSV row
per control period, flushed to the operating system at least every ``flush_every`` s of wall time
and to the disk (fsync) at least every ``sync_every`` s, so an executor that is killed mid-plan
loses at most the last ``flush_every`` s of rows (the power failing: ``sync_every``). The complete
log (log.npz) is still written at the end; this one is the record of a run that never ended.

Columns: the executor's log keys (robot_interface.executor._LOG_KEYS), vectors as ``key_0 .. key_n``;
SI units (s, rad, m, N, N m), booleans as 0/1. The file is created with the first row (a plan
refused before any motion leaves none)."""
from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

FLUSH_EVERY_S = 0.25
SYNC_EVERY_S = 1.0


class LiveLog:
    def __init__(self, path, flush_every: float = FLUSH_EVERY_S, sync_every: float = SYNC_EVERY_S):
        self.path = Path(path)
        self.flush_every, self.sync_every = float(flush_every), float(sync_every)
        self._fh = None
        self._keys = None
        self._flushed = self._synced = time.monotonic()
        self.rows = 0

    def _open(self, row: dict) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._keys = list(row)
        names = []
        for k in self._keys:
            n = np.size(row[k])
            names += [k] if np.ndim(row[k]) == 0 else [f"{k}_{i}" for i in range(n)]
        self._fh = open(self.path, "w", encoding="utf-8", newline="\n")
        self._fh.write(",".join(names) + "\n")

    def __call__(self, row: dict) -> None:
        if self._fh is None:
            self._open(row)
        vals = []
        for k in self._keys:
            vals.extend(np.asarray(row[k], float).ravel().tolist())
        self._fh.write(",".join(repr(float(v)) for v in vals) + "\n")
        self.rows += 1
        now = time.monotonic()
        if now - self._flushed >= self.flush_every:
            self._fh.flush()
            self._flushed = now
            if now - self._synced >= self.sync_every:
                os.fsync(self._fh.fileno())
                self._synced = now

    def close(self) -> None:
        if self._fh is not None and not self._fh.closed:
            self._fh.flush()
            os.fsync(self._fh.fileno())
            self._fh.close()


def read_live_log(path) -> dict:
    """The columns of a live log (a torn last line, from a kill mid-write, is dropped)."""
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    if not lines:
        return {}
    names = lines[0].split(",")
    rows = []
    for line in lines[1:]:
        cells = line.split(",")
        if len(cells) != len(names):
            continue
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            continue
    a = np.array(rows, float).reshape(-1, len(names))
    return {n: a[:, i] for i, n in enumerate(names)}
