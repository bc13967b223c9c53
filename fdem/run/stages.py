"""Run protocols as data (the idea of YADE's engine lists and PyRunner): periodic actions and
stages. A run executes its stages in order; in each it advances the solver from one action step
to the next (in C++, many steps per call) and fires the actions due there, in their order. An
action may end the stage (``run.end_stage(reason)``): the remaining actions of that round fire
as at a stage end (those with ``at_end``), then the next stage begins. Doc: docs/architecture.md
("Runs, stages and actions").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable


@dataclass
class Every:
    """fn(run) every `steps` steps of the run's step counter (due when step % steps == 0), and
    at the end of every stage if `at_end`. steps = 0: only at stage ends (and at the start)."""
    steps: int
    fn: Callable
    name: str = ""
    at_end: bool = True

    def due(self, step: int) -> bool:
        return self.steps > 0 and step % self.steps == 0

    def next_step(self, step: int) -> float:
        return (step // self.steps + 1) * self.steps if self.steps > 0 else math.inf


@dataclass
class At:
    """fn(run) once, when the run reaches step `step` (e.g. the release of a node set)."""
    step: int
    fn: Callable
    name: str = ""
    at_end: bool = False

    def due(self, step: int) -> bool:
        return step == self.step

    def next_step(self, step: int) -> float:
        return self.step if self.step > step else math.inf


@dataclass
class Stage:
    """One part of a protocol (pack, consolidate, shear, ...).

    steps     its length in steps (or ``duration`` seconds: steps = ceil(duration/dt)); None: until
              an action ends it (then ``max_steps`` bounds it)
    actions   its own actions, after the run's
    enter     fn(run) at its start (change loads, platen motion, ...); ``exit`` at its end
    skip      fn(run) -> bool, asked when the stage would begin: True skips it (no enter, no
              step, no exit), e.g. a repeat of a cycle whose aim an earlier one reached
    """
    name: str
    steps: int | None = None
    duration: float | None = None
    max_steps: int | None = None
    actions: list = field(default_factory=list)
    enter: Callable | None = None
    exit: Callable | None = None
    skip: Callable | None = None

    def length(self, dt: float) -> int | None:
        if self.steps is not None:
            return max(0, int(self.steps))
        if self.duration is not None:
            return max(1, int(math.ceil(self.duration / dt - 1e-9)))
        return self.max_steps
