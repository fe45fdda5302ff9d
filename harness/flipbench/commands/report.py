"""`flipbench report [NAME]`: regenerate the report of reports/NAME/plan.yaml under --out.

NAME is a folder of reports/ (thesis, quick, full) or a path to a plan file
or its folder; without it, the full profile (--quick: the quick one). The
quick and full profiles are the threshold report, accuracy vs cost, stage
breakdown and renders; `thesis` is the thesis's experiment (Table 4, the
threshold map, local vs global scope on a small blob).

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
    p.add_argument("name", nargs="?", metavar="NAME",
                   help="report plan: thesis | quick | full (reports/NAME/plan.yaml) or a plan path")
    p.add_argument("--quick", action="store_true", help="the ~2 minute profile (CI); same as NAME=quick")
    p.add_argument("--out", default="runs/report", metavar="DIR", help="report folder (default runs/report)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the accuracy-vs-cost sweep on this Dask scheduler (default: local)")
    p.set_defaults(handler=run)


def run(args) -> int:
    from ..report.build import build_report  # matplotlib and friends: only when a report is made
    from ..report.profiles import CASES, load_profile

    if not CASES.is_dir():
        print(f"flipbench report: the case library {CASES} is missing (run from a source checkout)",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    from ..cases import CaseError
    from ..report.plan import load_plan

    if args.quick and args.name not in (None, "quick"):
        print(f"flipbench report: --quick names the quick report; drop it or NAME={args.name}", file=sys.stderr)
        return EXIT_BAD_INPUT
    name = args.name or ("quick" if args.quick else "full")
    try:
        plan = load_plan(name)
    except CaseError as exc:
        print(exc, file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        if plan.plan.profile is None:
            from ..report.thesis import build_thesis_report

            return build_thesis_report(plan, args.out)
        return build_report(args.out, load_profile(plan.plan.profile), scheduler=args.scheduler)
    except SweepError as exc:
        print(f"flipbench report: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
