"""`flipbench gate`: the CI regression gate (stress cases + short main cases vs committed baselines).

Runs the gate suite on both solvers into --out (or reads --results), then
compares every metric with reference/baselines/: exit 0 when nothing
regressed, 1 with one REGRESSION line per failing metric (case, solver,
metric, baseline, current, tolerance), 2 for a broken run or bad input.
A missing baseline is reported and is not a failure. --update rewrites the
baselines from this run, stamped with the commit and machine.
"""

from __future__ import annotations

import sys
from pathlib import Path

from .. import gate, gate_runs
from ..cli import EXIT_BAD_INPUT, EXIT_FAIL, EXIT_OK, add_set_option


def register(sub) -> None:
    p = sub.add_parser("gate", help="run the CI regression gate against the baselines", description=__doc__)
    p.add_argument("--baseline", default=str(gate.DEFAULT_BASELINES), metavar="DIR",
                   help="folder of baseline JSON files (default: reference/baselines)")
    p.add_argument("--results", default=None, metavar="DIR",
                   help="compare an existing results folder instead of running the suite")
    p.add_argument("--out", default="runs/gate", metavar="DIR",
                   help="where the suite's runs go (default: runs/gate; replaced)")
    p.add_argument("--only", action="append", default=[], metavar="NAME",
                   help="run / compare only this suite entry or timing pair (repeatable)")
    add_set_option(p)
    p.add_argument("--update", action="store_true", help="rewrite the baselines from this run")
    p.add_argument("-v", "--verbose", action="store_true", help="also print metrics that are fine")
    p.set_defaults(handler=run)


def _log(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def run(args) -> int:
    try:
        entries, pairs = gate_runs.select(args.only)
        if args.results is not None:
            results = Path(args.results)
            if not results.is_dir():
                raise gate_runs.GateError(f"--results {results}: no such folder")
            if args.overrides:
                raise gate_runs.GateError("--set applies to runs; it cannot change an existing --results folder")
        else:
            results = Path(args.out)
            loaded = gate_runs.validate(entries, pairs, args.overrides)
            gate_runs.run_entries(entries, loaded, results, log=_log)
            gate_runs.run_timing(pairs, results, args.overrides, log=_log)
        got = gate.collect(results, entries, pairs)
        if args.update:
            return _update(got, Path(args.baseline), entries, pairs, args.overrides)
        findings = gate.judge_against_baselines(got, Path(args.baseline), entries, pairs)
    except gate_runs.GateError as exc:
        print(f"flipbench gate: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return _report(findings, args.verbose)


def _update(got, baselines: Path, entries, pairs, overrides) -> int:
    if got.broken:
        for finding in got.broken:
            print(finding.line(), file=sys.stderr)
        print("flipbench gate: baselines not updated: some runs are broken", file=sys.stderr)
        return EXIT_BAD_INPUT
    for path in gate.update_baselines(got, baselines, entries, pairs, overrides):
        print(f"wrote {path}")
    return EXIT_OK


def _report(findings, verbose: bool) -> int:
    counts: dict[str, int] = {}
    for finding in findings:
        counts[finding.kind] = counts.get(finding.kind, 0) + 1
        if finding.kind == "broken":
            print(finding.line(), file=sys.stderr)
        elif finding.kind != "ok" or verbose:
            print(finding.line())
    print("gate: " + ", ".join(f"{n} {kind.replace('_', ' ')}" for kind, n in sorted(counts.items())))
    if counts.get("broken"):
        return EXIT_BAD_INPUT
    return EXIT_FAIL if counts.get("regression") else EXIT_OK
