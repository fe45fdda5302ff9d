"""Where sweep points run: in process, on a local pool of spawned workers, or on a Dask cluster.

Each executor yields (planned point, result or exception) as points finish;
`Progress` shows them as a live bar on a terminal, one line each otherwise.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import itertools
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

from .sweep_cache import PlannedPoint
from .sweep_file import Point, SweepError

PointFn = Callable[[Point], dict]


def _die_with_parent(parent: int) -> None:
    """Worker initializer: exit when the sweep process dies, even by kill -9."""
    with contextlib.suppress(Exception):  # Linux: the kernel sends SIGKILL when the parent exits
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)

    def watch() -> None:  # elsewhere (and as a second guard): poll for reparenting
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def local_results(todo: Iterator[PlannedPoint], point_fn: PointFn, workers: int
                   ) -> Iterator[tuple[PlannedPoint, Any]]:
    """(planned, result or exception) as points finish, on `workers` spawned processes.

    Points are submitted a few at a time as earlier ones finish, so planning
    (validating each case) overlaps the runs instead of preceding them.
    """
    if workers <= 1:  # in-process: no spawn cost, same numbers
        for planned in todo:
            try:
                yield planned, point_fn(planned.point)
            except Exception as exc:  # noqa: BLE001 - one broken point must not lose the others
                yield planned, exc
        return
    # spawn, not fork: the C++ solver's OpenMP runtime does not survive a fork.
    context = multiprocessing.get_context("spawn")
    pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=context,
                                  initializer=_die_with_parent, initargs=(os.getpid(),))
    running: dict[cf.Future, PlannedPoint] = {}
    try:
        for planned in itertools.chain(todo, [None]):
            if planned is not None:
                running[pool.submit(point_fn, planned.point)] = planned
                if len(running) < 2 * workers:
                    continue
            while running and (planned is None or len(running) >= 2 * workers):
                finished, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
                for future in finished:
                    exc = future.exception()
                    yield running.pop(future), exc if exc is not None else future.result()
    except BaseException:  # Ctrl-C: drop the queue, do not wait for running points
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def dask_results(todo: Iterator[PlannedPoint], point_fn: PointFn, scheduler: str
                  ) -> Iterator[tuple[PlannedPoint, Any]]:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise SweepError("--scheduler needs dask.distributed: pip install 'flipbench[dist]'") from None
    try:
        client = Client(scheduler, timeout="10s")
    except (OSError, TimeoutError) as exc:
        raise SweepError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
    with client:
        todo = list(todo)
        futures = client.map(point_fn, [p.point for p in todo], key=[f"point-{p.key}" for p in todo],
                             pure=False)
        by_key = {f.key: p for f, p in zip(futures, todo)}
        for future in as_completed(futures):
            planned = by_key[future.key]
            try:
                yield planned, future.result()
            except Exception as exc:  # noqa: BLE001 - one broken point must not lose the others
                yield planned, exc


class Progress:
    """A live bar on a terminal; otherwise one line per finished point (CI logs, pipes)."""

    def __init__(self, total: int, enabled: bool, live: bool | None = None, stream=None):
        self.total, self.done, self.enabled = total, 0, enabled
        self.stream = stream or sys.stderr
        self.live = enabled and (self.stream.isatty() if live is None else live)
        self.started = time.perf_counter()
        self._bar = None
        if self.live:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )
            from rich.progress import Progress as RichProgress

            self._bar = RichProgress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                     TimeElapsedColumn(), TimeRemainingColumn(),
                                     console=Console(file=self.stream), transient=False)
            self._task = self._bar.add_task("sweep", total=total)

    def __enter__(self):
        if self._bar:
            self._bar.start()
        return self

    def __exit__(self, *exc):
        if self._bar:
            self._bar.stop()

    def advance(self, what: str, status: str) -> None:
        self.done += 1
        if self._bar:
            self._bar.update(self._task, advance=1, description=what[:60])
        elif self.enabled:
            elapsed = time.perf_counter() - self.started
            print(f"sweep [{self.done}/{self.total}] {status:<6} {what} ({elapsed:.0f} s)",
                  file=self.stream, flush=True)
