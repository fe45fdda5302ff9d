"""The one stepping loop: a solver stepped to the case's end, its states handed to sinks.

    sim = Simulation(solver, case, [run_folder_sink, samples])
    sim.run()                    # or: while not sim.finished: sim.step()

`Simulation` owns what every run shares: when it is finished (the end time,
within a relative 1e-9 of output_every, or max_steps), which states are
output states (t = 0, each output time, and the state it stopped at), and
the check that each step advances time. What is done with the states and
steps is a sink's business: the run-folder sink (runner.RunFolderSink), in-memory
samples (report/runs.py), the stability watcher (stability.py), step
timings (`StepTimes`, for the gate's and `flipbench bench`'s timings).

Several simulations stepped side by side for a timing comparison go
through `step_interleaved`, which rotates their order every round
(timing.interleaved_order).
"""

from __future__ import annotations

import math
import time as _clock
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from . import timing
from .vocabulary import StepStats


@dataclass(frozen=True)
class Step:
    """One step as a sink sees it: the solver's stats and the call's own cost from outside."""

    stats: StepStats
    call_ns: int  # wall time of the solver.step() call [ns]
    cpu_ns: int  # process CPU time of the call [ns]


class Sink(Protocol):
    """Receives a simulation's states and steps; every method is optional (see `_notify`)."""

    def on_output(self, sim: Simulation, steps: list[Step]) -> None:
        """An output state: t = 0 (no steps), an output time, or where the run stopped.
        `steps` are the steps since the previous output state."""

    def on_step(self, sim: Simulation, step: Step) -> None:
        """A step was taken (before on_output of the state it reached)."""


def output_times(case: Any) -> list[float]:
    """Output times after t = 0: every multiple of output_every up to end, and end itself."""
    every, end = case.time.output_every, case.time.end
    count = math.floor(end / every + 1e-9)
    limit = case.time.max_steps
    if limit is not None and count > limit:  # a step reaches at most one output time
        return [k * every for k in range(1, limit + 1)]
    times = [k * every for k in range(1, count + 1)]
    if not times or end - times[-1] > 1e-9 * every:
        times.append(end)
    return [t for t in times if t > 0]


class Simulation:
    """Steps one solver through one case, notifying sinks.

    `end` and `max_steps` default to the case's; `outputs` (times after 0)
    to `output_times(case)`. `end=math.inf` with a `max_steps` gives a fixed
    number of steps (timings).
    """

    def __init__(self, solver: Any, case: Any, sinks: Iterable[Any] = (), *,
                 end: float | None = None, max_steps: int | None | str = "case",
                 outputs: Sequence[float] | None = None):
        self.solver = solver
        self.case = case
        self.sinks = list(sinks)
        self.end = case.time.end if end is None else end
        self.max_steps = case.time.max_steps if max_steps == "case" else max_steps
        self.tolerance = 1e-9 * case.time.output_every
        self._outputs = list(output_times(case) if outputs is None else outputs)
        self._next = 0  # index of the next output time not reached yet
        self._since_output: list[Step] = []
        self._started = False

    @property
    def time(self) -> float:
        return self.solver.time

    @property
    def steps(self) -> int:
        return self.solver.steps

    @property
    def finished(self) -> bool:
        if self.max_steps is not None and self.solver.steps >= self.max_steps:
            return True
        return self.solver.time >= self.end - self.tolerance

    def start(self) -> None:
        """Hand the initial state (t = 0) to the sinks; `step` and `run` call it first."""
        if not self._started:
            self._started = True
            self._notify("on_output", [])

    def step(self) -> Step:
        """Take one step (the caller checks `finished` first); an output when one is reached."""
        self.start()
        before = self.solver.time
        begin, cpu = _clock.perf_counter_ns(), _clock.process_time_ns()
        stats = self.solver.step()
        step = Step(stats, _clock.perf_counter_ns() - begin, _clock.process_time_ns() - cpu)
        if not stats["time"] > before:
            raise RuntimeError(f"the solver did not advance (time {before} s, dt {stats['dt']} s)")
        self._since_output.append(step)
        self._notify("on_step", step)
        if self._reached_output() or self.finished:
            steps, self._since_output = self._since_output, []
            self._notify("on_output", steps)
        return step

    def _reached_output(self) -> bool:
        reached = False
        while self._next < len(self._outputs) and self.solver.time >= self._outputs[self._next] - self.tolerance:
            self._next += 1
            reached = True
        return reached

    def run(self) -> Simulation:
        self.start()
        while not self.finished:
            self.step()
        return self

    def _notify(self, event: str, payload: Any) -> None:
        for sink in self.sinks:
            handler = getattr(sink, event, None)
            if handler is not None:
                handler(self, payload)


def step_interleaved(simulations: dict[str, Simulation], rounds: int | None = None,
                     rotate: bool = True) -> None:
    """Step every simulation once per round, skipping those that have finished, for `rounds`
    rounds (None: until all have finished). The order is the dict's, rotated each round
    (timing.interleaved_order) unless `rotate` is False."""
    names = list(simulations)
    repeat = 0
    while (repeat < rounds) if rounds is not None else not all(s.finished for s in simulations.values()):
        for name in timing.interleaved_order(names, repeat) if rotate else names:
            if not simulations[name].finished:
                simulations[name].step()
        repeat += 1


@dataclass
class StepTimes:
    """Sink: every step taken (after `warmup`), for timings and stage medians."""

    warmup: int = 0
    steps: list[Step] = field(default_factory=list)
    seen: int = 0

    def on_step(self, sim: Simulation, step: Step) -> None:
        self.seen += 1
        if self.seen > self.warmup:
            self.steps.append(step)

    @property
    def stats(self) -> list[StepStats]:
        return [s.stats for s in self.steps]

    def total_ms(self) -> list[float]:
        return [s.stats["total_ns"] / 1e6 for s in self.steps]
