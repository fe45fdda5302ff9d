"""`flipbench report`: the threshold report, accuracy vs cost, stage breakdown and renders.

Writes DIR/report.md, a self-contained DIR/index.html, a PNG per figure, a
CSV per table and DIR/metadata.json. The default profile takes about 10
minutes on a 2-core machine; --quick about 2 (CI). The accuracy-vs-cost
sweep is cached under DIR/sweep/, so a second report reuses its points.
"""

from __future__ import annotations

import sys

from ..sweep import SweepError

EXIT_BAD_INPUT = 2


def register(sub) -> None:
    p = sub.add_parser("report", help="write the performance and accuracy report", description=__doc__)
    p.add_argument("--quick", action="store_true", help="the ~2 minute profile (CI)")
    p.add_argument("--out", default="runs/report", metavar="DIR", help="report folder (default runs/report)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the accuracy-vs-cost sweep on this Dask scheduler (default: local)")
    p.set_defaults(handler=run)


def run(args) -> int:
    from ..report.build import build_report  # matplotlib and friends: only when a report is made
    from ..report.profiles import CASES, PROFILES

    if not CASES.is_dir():
        print(f"flipbench report: the case library {CASES} is missing (run from a source checkout)",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    profile = PROFILES["quick" if args.quick else "full"]()
    try:
        return build_report(args.out, profile, scheduler=args.scheduler)
    except SweepError as exc:
        print(f"flipbench report: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
