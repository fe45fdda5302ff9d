"""`flipbench compare RUN_A RUN_B`: the difference per metric of two run folders.

Rows are aligned by output time. Writes compare.csv and compare.json to
--out (default: the folder holding both runs, e.g. runs/dam_break_2d/ for
its cpp/ and python/ runs; never the current folder). Exit 0 when every metric with a
tolerance is within it, 1 when one exceeds it, 2 for unreadable runs or bad
tolerances. Default tolerances: RUN_A's case `checks.compare`.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from .. import run_comparison
from ..cli import EXIT_BAD_INPUT, EXIT_FAIL, EXIT_OK


def register(sub) -> None:
    p = sub.add_parser("compare", help="compare two run folders metric by metric", description=__doc__)
    p.add_argument("run_a", metavar="RUN_A", help="a run folder, e.g. runs/dam_break_2d/cpp")
    p.add_argument("run_b", metavar="RUN_B", help="the other run folder, e.g. runs/dam_break_2d/python")
    p.add_argument("--tol", action="append", default=[], metavar="COLUMN=VALUE",
                   help="absolute tolerance for a metrics.csv column (repeatable; overrides the case)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="where compare.csv/.json go (default: the runs' common parent folder)")
    p.set_defaults(handler=run)


def default_out(run_a: str, run_b: str) -> Path:
    """The folder holding both runs; RUN_A's parent when they share nothing but the root."""
    a, b = Path(run_a).resolve(), Path(run_b).resolve()
    common = Path(os.path.commonpath([a, b]))
    if common in (a, b):  # one run inside the other, or the same run twice
        common = common.parent
    return common if common != Path(common.anchor) else a.parent


def solver_folder_hint(folder: str) -> str | None:
    """For a case folder (runs/<case>/) given instead of a run folder: which solver folders it holds."""
    path = Path(folder)
    if not path.is_dir() or (path / "metrics.csv").is_file():
        return None
    runs = sorted(p for p in path.iterdir() if (p / "metrics.csv").is_file())
    if not runs:
        return None
    example = " ".join(str(p) for p in (runs * 2)[:2])
    return (f"{folder} holds run folders, not a run: {', '.join(p.name for p in runs)}; "
            f"compare two of them, e.g. flipbench compare {example}")


def run(args) -> int:
    for folder in (args.run_a, args.run_b):
        hint = solver_folder_hint(folder)
        if hint:
            print(f"flipbench compare: {hint}", file=sys.stderr)
            return EXIT_BAD_INPUT
    try:
        tolerances = run_comparison.parse_tolerances(args.tol)
        comparison = run_comparison.compare_runs(args.run_a, args.run_b, tolerances)
    except run_comparison.CompareError as exc:
        print(f"flipbench compare: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    hash_a = comparison.a.summary.get("case_hash")
    hash_b = comparison.b.summary.get("case_hash")
    print(f"{comparison.a.folder} vs {comparison.b.folder}: {comparison.times} output times aligned"
          + (f" ({comparison.only_a} only in A, {comparison.only_b} only in B)"
             if comparison.only_a or comparison.only_b else ""))
    if hash_a and hash_b and hash_a != hash_b:
        print(f"  note: different cases (hash {hash_a[:12]} vs {hash_b[:12]})")
    print(run_comparison.format_table(comparison))
    csv_path, json_path = run_comparison.write_comparison(comparison, args.out or default_out(args.run_a, args.run_b))
    verdict = "all within tolerance" if comparison.passed else "some metric exceeds its tolerance"
    print(f"{verdict}; wrote {csv_path} and {json_path}")
    return EXIT_OK if comparison.passed else EXIT_FAIL
