"""SPlisHSPlasH (DFSPH) behind the harness's solver interface: `--solver splishsplash`.

The peer runs in a spawned worker process (splishsplash_worker.py) from a
scene written from the case (splishsplash_scene.py), and is stepped one SPH
step at a time, each step capped so it lands on the harness's output times.
It has no grid: the faces, cell types and pressure views are None, so the
harness measures density, volume, fronts and energies from the particles on
the case grid (metrics/), exactly as for the grid solvers, and reports the
divergence as not available. Quasi-2D cases run as 2D; each 2D particle is
placed at a fixed depth (a low-discrepancy sequence over the slab) so the
case grid sees the same volume per particle as flipbench's own seeding.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import importlib.util
import json
import math
import multiprocessing
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from ..output import write_text
from ..schema import Case
from ..vocabulary import empty_step_stats
from . import splishsplash_scene, splishsplash_worker

NAME = "splishsplash"
#: Seconds to wait for the worker to load the peer and build its boundary maps.
START_TIMEOUT = 600.0
#: Seconds one SPH step may take before the worker counts as hung.
STEP_TIMEOUT = 600.0
_GOLDEN = 0.6180339887498949


# Without the wheel the registry reports the solver as unavailable (solver_api.solver_problem);
# the wheel itself is imported only in the worker process.
if importlib.util.find_spec("pysplishsplash") is None:
    raise ImportError("SPlisHSPlasH is not installed (pip install 'flipbench[peers]')")


def cache_root() -> Path:
    """Where scenes and their boundary volume maps are kept between runs.

    Building the volume map of a wall box takes tens of seconds to minutes;
    SPlisHSPlasH caches it beside the scene file, so scenes live in a
    per-user cache folder keyed by their content ($FLIPBENCH_CACHE, else
    $XDG_CACHE_HOME/flipbench, else ~/.cache/flipbench).
    """
    root = os.environ.get("FLIPBENCH_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "flipbench")
    return Path(root) / NAME


def scene_folder(case: Case) -> Path:
    """The cache folder of `case`'s scene, with the cube mesh and the scene file written."""
    key = json.dumps(splishsplash_scene.scene(case, Path("box.obj")), sort_keys=True)
    folder = cache_root() / hashlib.sha256(key.encode()).hexdigest()[:16]
    folder.mkdir(parents=True, exist_ok=True)
    mesh = folder / "box.obj"
    splishsplash_scene.write_box_mesh(mesh)
    scene_file = folder / "scene.json"
    text = json.dumps(splishsplash_scene.scene(case, mesh), indent=1)
    write_text(scene_file, text)  # temp + rename: concurrent runs share this cache folder
    return folder


class UnsupportedCase(ValueError):
    """The case asks for something SPH cannot do (one line naming the key)."""


def refusal(case: Case) -> str | None:
    """One line naming the first case setting SPlisHSPlasH cannot honour, or None."""
    found = splishsplash_scene.unsupported(case)
    if not found:
        return None
    key, reason = found[0]
    return f"{case.name}: {key}: not supported by --solver {NAME} ({reason})"


class SplishSplashSolver:
    name = NAME
    version = f"pysplishsplash {importlib.metadata.version('pysplishsplash')}"
    precision = "float32"
    has_grid = False  # the harness measures it from its particles only
    refusal = staticmethod(refusal)

    def __init__(self, case: Case, particles: Any = None, threads: int | None = None):
        problem = refusal(case)
        if problem:
            raise UnsupportedCase(problem)
        self.case = case
        self.threads = threads or 1
        self.layout = splishsplash_scene.layout(case)
        self._time = 0.0
        self._steps = 0
        self._state: tuple[np.ndarray, np.ndarray] | None = None
        scene_file = scene_folder(case) / "scene.json"
        self._folder = tempfile.TemporaryDirectory(prefix="flipbench-sph-")  # the peer's log
        context = multiprocessing.get_context("spawn")
        self._conn, child = context.Pipe()
        self._process = context.Process(
            target=splishsplash_worker.main, args=(child, str(scene_file), self._folder.name, self.threads),
            daemon=True)
        self._process.start()
        child.close()
        self.count = self._receive("ready", START_TIMEOUT)[1]

    # ----------------------------------------------------------------- protocol with the worker

    def _receive(self, expected: str, timeout: float) -> tuple:
        if not self._conn.poll(timeout):
            self.close()
            raise RuntimeError(f"{NAME}: the peer did not answer within {timeout:.0f} s")
        try:
            message = self._conn.recv()
        except EOFError:
            code = self._process.exitcode
            self.close()
            raise RuntimeError(f"{NAME}: the peer process died (exit code {code})") from None
        if message[0] == "error":
            self.close()
            raise RuntimeError(f"{NAME}: {message[1]}")
        if message[0] != expected:
            raise RuntimeError(f"{NAME}: expected {expected!r} from the peer, got {message[0]!r}")
        return message

    def close(self) -> None:
        if self._process.is_alive():
            try:
                self._conn.send(("stop",))
            except (BrokenPipeError, OSError):
                pass
            self._process.join(5)
            if self._process.is_alive():
                self._process.kill()
        self._folder.cleanup()

    def __del__(self) -> None:
        if hasattr(self, "_process"):
            self.close()

    # ----------------------------------------------------------------- stepping

    @property
    def time(self) -> float:
        return self._time

    @property
    def steps(self) -> int:
        return self._steps

    def _next_output(self) -> float:
        every, end = self.case.time.output_every, self.case.time.end
        k = math.floor(self._time / every + 1e-9) + 1
        return min(k * every, end) if self._time < end else k * every

    def step(self, land_on: float | None = None) -> dict[str, Any]:
        target = self._next_output() if land_on is None else min(land_on, self._next_output())
        self._conn.send(("step", target))
        _, t, dt, ns = self._receive("stepped", STEP_TIMEOUT)
        # SPlisHSPlasH keeps time in float32: snap onto the target it was capped to.
        self._time = target if abs(t - target) <= 1e-6 * max(1.0, target) else float(t)
        self._steps += 1
        self._state = None
        return empty_step_stats(step=self._steps, time=self._time, dt=float(dt), total_ns=int(ns),
                                pressure_residual=math.nan, dc_residual=math.nan,
                                max_speed=math.nan, cfl_dt=math.nan)

    def advance_to(self, t: float) -> list[dict[str, Any]]:
        taken = []
        while self._time < t - 1e-12:
            taken.append(self.step(land_on=t))
        return taken

    def run_stage(self, stage: str) -> int:
        raise NotImplementedError(f"{NAME} has no flipbench stages (it steps as a whole)")

    # ----------------------------------------------------------------- views

    def _fetch(self) -> tuple[np.ndarray, np.ndarray]:
        if self._state is None:
            self._conn.send(("state",))
            _, x, v = self._receive("state", STEP_TIMEOUT)
            if self.layout.two_d:
                x = x.copy()
                x[:, 2] = self.layout.depth * ((np.arange(len(x)) * _GOLDEN + 0.5) % 1.0)
            self._state = (x, v)
        return self._state

    @property
    def positions(self) -> np.ndarray:
        return self._fetch()[0]

    @property
    def velocities(self) -> np.ndarray:
        return self._fetch()[1]

    @property
    def particle_ids(self) -> np.ndarray:
        return np.arange(self.count)

    # No grid: the harness measures from the particles.
    density = cell_type = u = v = w = pressure = None
