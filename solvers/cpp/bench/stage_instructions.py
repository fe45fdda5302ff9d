#!/usr/bin/env python3
"""Instructions per particle and step, by stage, from a callgrind profile of flipcore_bench.

    valgrind --tool=callgrind --callgrind-out-file=cg.out \\
        build/cpp/bench/flipcore_bench dense_blob --threads 1 --warmup 10 --steps 7
    python3 solvers/cpp/bench/stage_instructions.py cg.out --particles 120050 --steps 7 [BASE.out]

flipcore_bench zeroes the callgrind counters after its warm-up, so the profile
holds the timed steps only. Each stage is the inclusive count of the function
Solver::step calls for it (solver.cpp). Instruction counts do not depend on the
machine's load, so two builds compare on a shared machine. With a second
profile (BASE) it prints both and the ratio new / base.
"""

from __future__ import annotations

import argparse
import re
import subprocess

STAGES = {  # stage name -> the function solver.cpp times for it
    "density_estimate": "flipcore::density_estimate_stage(",
    "density_correction": "flipcore::correct_density(",
    "p2g": "flipcore::particles_to_grid(",
    "forces": "flipcore::apply_gravity(",
    "viscosity": "flipcore::apply_viscosity(",
    "pressure": "flipcore::project_pressure(",
    "extrapolate": "flipcore::extrapolate_velocity(",
    "g2p": "flipcore::grid_to_particles(",
    "advect": "flipcore::advect_particles(",
    "step": "flipcore::Solver::step()",
}
LINE = re.compile(r"^\s*([\d,]+)\s+\([\s\d.]+%\)\s+\S*?:(.*)$")


def stage_counts(profile: str) -> dict[str, int]:
    text = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--threshold=100", profile],
                          check=True, capture_output=True, text=True).stdout
    counts: dict[str, int] = {}
    for line in text.splitlines():
        match = LINE.match(line)
        if not match:
            continue
        for stage, function in STAGES.items():
            if match.group(2).startswith(function) and stage not in counts:
                counts[stage] = int(match.group(1).replace(",", ""))
    return counts


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("profile", help="callgrind.out of the build to report")
    parser.add_argument("base", nargs="?", default=None, help="callgrind.out of a base build to compare with")
    parser.add_argument("--particles", type=int, required=True)
    parser.add_argument("--steps", type=int, required=True)
    args = parser.parse_args()
    per = float(args.particles * args.steps)
    new = stage_counts(args.profile)
    base = stage_counts(args.base) if args.base else {}
    print(f"instructions per particle and step ({args.particles} particles, {args.steps} steps)")
    print(f"  {'stage':<20} {'base':>8} {'new':>8} {'ratio':>6}" if base else f"  {'stage':<20} {'new':>8}")
    for stage in STAGES:
        if stage not in new and stage not in base:
            continue
        n = new.get(stage, 0) / per
        if base:
            b = base.get(stage, 0) / per
            ratio = f"{n / b:.2f}" if b else "-"
            print(f"  {stage:<20} {b:8.0f} {n:8.0f} {ratio:>6}")
        else:
            print(f"  {stage:<20} {n:8.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
