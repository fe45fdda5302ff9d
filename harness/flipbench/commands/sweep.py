"""`flipbench sweep SWEEP.yaml`: run every point of a sweep, cached, locally or on Dask."""

from __future__ import annotations

import sys

from ..sweep import SweepError, load_sweep, run_sweep

EXIT_OK, EXIT_FAIL, EXIT_BAD_INPUT = 0, 1, 2


def register(sub) -> None:
    p = sub.add_parser("sweep", help="run a sweep file (cached, resumable)", description=__doc__)
    p.add_argument("sweep", help="sweep YAML file (see sweeps/)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="Dask scheduler address (e.g. tcp://host:8786); default: a local process pool")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local worker processes (default: the number of cores)")
    p.add_argument("--out", default="runs/sweeps", metavar="DIR",
                   help="result folder; the sweep writes DIR/<name>/ (default runs/sweeps)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(handler=run)


def run(args) -> int:
    if args.workers is not None and args.workers < 1:
        print("flipbench sweep: --workers must be at least 1", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        sweep = load_sweep(args.sweep)
        out = f"{args.out.rstrip('/')}/{sweep.name}"
        outcome = run_sweep(sweep, out, workers=args.workers, scheduler=args.scheduler,
                            progress=not args.no_progress)
    except SweepError as exc:
        print(f"flipbench sweep: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"{len(outcome.records)} points: {outcome.ran} run, {outcome.cached} from the cache, "
          f"{outcome.failed} failed; results in {out}/results.csv")
    for record in outcome.records:
        if "error" in record:
            print(f"  failed: {record['point']['study']}/{record['point']['solver']} "
                  f"{' '.join(record['point']['overrides'])}: {record['error']}", file=sys.stderr)
    return EXIT_BAD_INPUT if outcome.failed else EXIT_OK
