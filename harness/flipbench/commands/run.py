"""`flipbench run CASE`: run a case on one or more solvers and write DIR/<case>/<solver>/.

Exit 0 when every check of every solver passes, 1 when a check fails, 2 for
bad input, an existing run folder without --overwrite, a crashed or an
interrupted run. The run folder is described in docs/run-folder.md.
"""

from __future__ import annotations

import os
import sys
import time
from contextlib import nullcontext
from pathlib import Path

from .. import disk, runner
from ..cases import load_case
from ..checks import format_table
from ..cli import (
    EXIT_BAD_INPUT,
    EXIT_OK,
    add_case_argument,
    add_set_option,
    add_solver_option,
    selected_solvers,
    threads_problem,
)
from ..run_folder import RunFolderError


def register(sub) -> None:
    p = sub.add_parser("run", help="run a case and write its run folder", description=__doc__)
    add_case_argument(p)
    add_solver_option(p, "default: the case's `solvers`")
    p.add_argument("--out", default="runs", metavar="DIR", help="root of the run folders (default: runs/)")
    add_set_option(p)
    p.add_argument("--threads", type=int, default=None, metavar="N", help="threads per solver")
    p.add_argument("--overwrite", action="store_true", help="replace an existing run folder")
    p.set_defaults(handler=run)


def _progress_enabled() -> bool:
    """A live bar only for a terminal, never in CI logs."""
    ci = os.environ.get("CI", "").strip().lower() in ("1", "true", "yes")
    return sys.stdout.isatty() and not ci


class _Bar:
    """A rich progress bar over simulated time, with steps/s and an ETA."""

    def __init__(self, label: str, end: float):
        from rich.progress import (
            BarColumn,
            Progress,
            ProgressColumn,
            TextColumn,
            TimeRemainingColumn,
        )
        from rich.text import Text

        class StepsPerSecond(ProgressColumn):
            def render(self, task):
                rate = task.fields["steps"] / task.elapsed if task.elapsed else 0.0
                return Text(f"{rate:7.1f} steps/s")

        self.progress = Progress(
            TextColumn("{task.description}"), BarColumn(),
            TextColumn("t = {task.completed:.4f} / {task.total:.4f} s"),
            StepsPerSecond(), TextColumn("ETA"), TimeRemainingColumn(), transient=True,
        )
        self.task = self.progress.add_task(label, total=max(end, 1e-12), steps=0)

    def __enter__(self):
        self.progress.start()
        return self

    def __exit__(self, *exc):
        self.progress.stop()

    def __call__(self, stats) -> None:
        self.progress.update(self.task, completed=stats["time"], steps=stats["step"])


def _report(result: runner.RunOutcome, seconds: float) -> None:
    s = result.summary
    steps, sim = s.get("steps", 0), s.get("sim_time", 0.0)
    rate = steps / seconds if seconds > 0 else 0.0
    print(f"{s.get('case')} / {result.solver}: {result.status}, {steps} steps to t = {sim:.4g} s "
          f"in {seconds:.1f} s ({rate:.1f} steps/s) -> {result.folder}")
    if result.error:
        print(f"  error: {result.error}")
    print(format_table(result.checks))


def _announce_disk(case, names: list[str], out: str) -> None:
    """What the run will write, before it writes (VTK files dominate; flipbench.disk)."""
    per_output, outputs = disk.bytes_per_output(case), disk.output_count(case)
    total = disk.run_bytes(case) * len(names)
    where = ", ".join(str(runner.run_folder(out, case, n)) for n in names)
    print(f"{case.name}: will write about {disk.human(total)} ({outputs} outputs x {disk.human(per_output)}"
          f"{f' x {len(names)} solvers' if len(names) > 1 else ''}) to {where}", flush=True)


def run(args) -> int:
    problem = threads_problem(args.threads)
    if problem:
        print(f"flipbench run: {problem}", file=sys.stderr)
        return EXIT_BAD_INPUT
    loaded = load_case(args.case, args.overrides)
    names = selected_solvers(args, loaded.case)
    problems = [p for name in names if (p := runner.preflight(loaded.case, name, args.out, args.overwrite))]
    if problems:
        for problem in problems:
            print(f"flipbench run: {problem}", file=sys.stderr)
        return EXIT_BAD_INPUT
    _announce_disk(loaded.case, names, args.out)
    status = EXIT_OK
    for number, name in enumerate(names, 1):
        if len(names) > 1:
            print(f"run [{number}/{len(names)}] {loaded.case.name} / {name} ...", flush=True)
        started = time.perf_counter()
        label = f"{loaded.case.name} / {name}"
        bar = _Bar(label, loaded.case.time.end) if _progress_enabled() else None
        try:
            with bar if bar else nullcontext():
                result = runner.run_case(loaded, name, Path(args.out), threads=args.threads,
                                         overwrite=args.overwrite, on_step=bar)
        except RunFolderError as exc:
            print(f"flipbench run: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        _report(result, time.perf_counter() - started)
        status = max(status, result.exit_code)
        if result.status == "interrupted":
            print("flipbench run: interrupted; files already written are kept", file=sys.stderr)
            break
    return status
