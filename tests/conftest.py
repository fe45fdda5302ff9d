"""Shared fixtures: a small dam-break case and a fake solver for runner tests.

`FakeSolver` implements vocabulary.SolverProtocol with trivial physics
(particles fall ballistically and are clamped into the domain, the grid is
still, no cell is ever solid: the test cases have no obstacles), so the runner, output and compare can be tested independently of
the real solvers.
"""

from __future__ import annotations

import math
import signal
import time as _time
from pathlib import Path

import numpy as np
import pytest
from flipbench.cases import load_case
from flipbench.vocabulary import CELL_AIR, CELL_FLUID, STAGES, empty_step_stats

ROOT = Path(__file__).resolve().parents[1]
DAM_BREAK_2D = ROOT / "cases" / "dam_break_2d" / "case.yaml"
#: A coarse, short dam break for tests; its reference checks are dropped (a 40 x 40 grid run
#: for 0.05 s is not a validation run: tests/validation/ holds those).
SMALL_DAM = ["domain.cells=[40,40,1]", "time.end=0.05", "checks.references={}"]


class FakeSolver:
    name = "fake"
    version = "0.0-test"
    precision = "float64"

    def __init__(self, case, particles, threads=None):
        self.case = case
        self.threads = threads
        self._x = particles.positions.astype(np.float64)
        self._v = particles.velocities.astype(np.float64)
        self._time, self._steps = 0.0, 0
        nx, ny, nz = case.cells
        self._u, self._v_face = np.zeros((nx + 1, ny, nz)), np.zeros((nx, ny + 1, nz))
        self._w, self._p = np.zeros((nx, ny, nz + 1)), np.zeros((nx, ny, nz))
        self._types = np.zeros((nx, ny, nz), dtype=np.uint8)

    @property
    def time(self):
        return self._time

    @property
    def steps(self):
        return self._steps

    def _next_output(self):
        every = self.case.time.output_every
        return min(self.case.time.end, (math.floor(self._time / every + 1e-9) + 1) * every)

    def step(self):
        start = _time.perf_counter_ns()
        h = self.case.cell_size
        speed = float(np.sqrt((self._v**2).sum(axis=1)).max()) if len(self._v) else 0.0
        cfl_dt = self.case.time.cfl * h / speed if speed > 0 else math.inf
        dt = min(cfl_dt, self.case.time.dt_max, self._next_output() - self._time)
        cells = np.clip(np.floor(self._x / h), 0, np.array(self.case.cells) - 1).astype(int)
        self._types[:] = CELL_AIR
        self._types[tuple(cells.T)] = CELL_FLUID
        self._v += dt * np.asarray(self.case.physics.gravity)
        self._x += dt * self._v
        eps = 1e-3 * h
        size = np.asarray(self.case.domain.size)
        clamped = (self._x < eps) | (self._x > size - eps)
        self._x = np.clip(self._x, eps, size - eps)
        self._v[clamped] = 0.0
        self._time += dt
        self._steps += 1
        stage_ns = {s: 1000 for s in STAGES if s not in ("density_correction", "pressure")}
        return empty_step_stats(step=self._steps, time=self._time, dt=dt, stage_ns=stage_ns,
                                total_ns=_time.perf_counter_ns() - start, max_speed=speed, cfl_dt=cfl_dt)

    def advance_to(self, t):
        out = []
        while self._time < t - 1e-12:
            out.append(self.step())
        return out

    positions = property(lambda self: self._x)
    velocities = property(lambda self: self._v)
    particle_ids = property(lambda self: np.arange(len(self._x)))
    density = property(lambda self: np.zeros(self.case.cells))
    cell_type = property(lambda self: self._types)
    u = property(lambda self: self._u)
    v = property(lambda self: self._v_face)
    w = property(lambda self: self._w)
    pressure = property(lambda self: self._p)


def fake_factory(name, case, particles, threads=None):
    return FakeSolver(case, particles, threads)


class CrashingSolver(FakeSolver):
    """Raises on its third step, as an unstable solver would."""

    def step(self):
        if self._steps == 2:
            raise RuntimeError("the CFL step 1e-9 s is below dt_min 1e-6 s: the simulation is unstable")
        return super().step()


@pytest.fixture
def small_dam():
    return load_case(DAM_BREAK_2D, SMALL_DAM)


@pytest.fixture
def fake_solver_factory():
    return fake_factory


@pytest.fixture
def ctrl_c_reaches_children():
    """For tests that send SIGINT to a child: a non-interactive shell starts a background job
    (as CI may start the tests) with SIGINT ignored, children inherit that, and Python then
    never raises KeyboardInterrupt, so the test would test the shell. While the test runs,
    SIGINT here has Python's handler, which exec resets to the default action in a child."""
    previous = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)
