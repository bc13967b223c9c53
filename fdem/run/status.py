"""A status line every few minutes of wall time, for runs without a progress bar (the log of a
long run in the background, `--no-progress`): the stage, its steps done and to its bound, the
rate since the last line and the wall time that rate gives to the bound. A stage that ends on a
criterion (a consolidation) may end before its bound. Only what is printed depends on the
clock; the run does not.
"""

from __future__ import annotations

import math
import time as wallclock
from datetime import datetime
from typing import Callable

STATUS_MINUTES = 10.0  # wall time between two lines of a run without a progress bar


def duration(seconds: float) -> str:
    """'2 h 05 min', '7 min', '40 s'."""
    if not math.isfinite(seconds):
        return "?"
    s = int(round(seconds))
    if s >= 3600:
        return f"{s // 3600} h {(s % 3600) // 60:02d} min"
    return f"{s // 60} min" if s >= 60 else f"{s} s"


class StatusLog:
    """Call update() after every advance; it writes a line when `every_s` of wall time have
    passed since the last one (or since the stage's first update, which sets the baseline)."""

    def __init__(self, every_s: float = 60.0 * STATUS_MINUTES, clock: Callable[[], float] = wallclock.perf_counter,
                 write: Callable[[str], None] = lambda line: print(line, flush=True),
                 now: Callable[[], datetime] = datetime.now, label: str = ""):
        self.every_s, self.clock, self.write, self.now = float(every_s), clock, write, now
        self.label = f"{label}: " if label else ""  # which run (a campaign's runs share a log)
        self._stage = None
        self._t = self._step = 0

    def update(self, stage: str, index: int, n_stages: int, step: int, started: int, end: float) -> str | None:
        """stage `index` of `n_stages` (from 0), begun at step `started`, bounded at step `end`
        (inf: no bound), now at `step`. Returns the line written, if any."""
        t = self.clock()
        if self._stage != (index, started):  # a new stage: its rate counts from here
            self._stage, self._t, self._step = (index, started), t, step
            return None
        if t - self._t < self.every_s or step == self._step or not t > self._t:
            return None
        rate = (step - self._step) / (t - self._t)
        line = f"[{self.now():%H:%M:%S}] {self.label}stage {index + 1}/{n_stages} {stage}: step {step - started:,}"
        if math.isfinite(end):
            left = max(end - step, 0)
            line += (f" of at most {int(end - started):,} ({100.0 * (step - started) / max(end - started, 1):.1f} %), "
                     f"{rate:.1f} steps/s, ~{duration(left / rate)} to the bound")
        else:
            line += f", {rate:.1f} steps/s"
        self.write(line)
        self._t, self._step = t, step
        return line
