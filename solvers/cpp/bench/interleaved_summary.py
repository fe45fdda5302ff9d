#!/usr/bin/env python3
"""Pools the runs of interleaved.sh and prints base against new per scene.

    interleaved_summary.py OUT BASE_COMMIT NEW_COMMIT SCENE...

For each SCENE and build it reads OUT/json/SCENE.BUILD.N.json (one flipcore_bench
--json result per repeat N) and writes OUT/SCENE.BUILD.json in the shape of
`flipbench bench --json`: median_ms and each stage's median are the medians over
the repeats of the per-run medians, iqr_ms the spread of those run medians
between repeats (how far the load moved the runs). Then it prints the pair with
`flipbench bench --compare` (a flipbench on PATH or in the checkout's .venv), or
the same columns itself when no flipbench is installed or when it refuses the
pair (the builds seed different particle counts, after a seeding change: the
table then states both counts).
"""

from __future__ import annotations

import glob
import json
import os
import shutil
import statistics
import subprocess
import sys


def spread(values: list[float]) -> dict[str, float]:
    quartiles = statistics.quantiles(values, n=4, method="inclusive") if len(values) > 1 else [values[0]] * 3
    return {"median_ms": round(statistics.median(values), 3), "iqr_ms": round(quartiles[2] - quartiles[0], 3),
            "min_ms": round(min(values), 3), "max_ms": round(max(values), 3)}


def read_json(path: str) -> dict:
    with open(path, encoding="utf-8") as handle:
        return json.load(handle)


def pool(paths: list[str], commit: str) -> dict:
    runs = [read_json(path) for path in paths]
    stage_names = list(runs[0]["stages"])
    stage_stats = {name: spread([run["stages"][name] for run in runs if name in run["stages"]])
                   for name in stage_names}
    step = spread([run["median_ms"] for run in runs])
    first = runs[0]
    return {"case": first["case"], "solver": first["solver"], "threads": first["threads"],
            "steps": sum(run["steps"] for run in runs), "repeats": len(runs), "particles": first["particles"],
            **step, "stages": {name: st["median_ms"] for name, st in stage_stats.items()},
            "stage_stats": stage_stats, "commit": commit,
            "run_medians_ms": [run["median_ms"] for run in runs]}


def flipbench_command() -> list[str] | None:
    repo = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
    for candidate in (shutil.which("flipbench"), os.path.join(repo, ".venv", "bin", "flipbench")):
        if candidate and os.access(candidate, os.X_OK):
            return [candidate]
    return None


def print_table(base: dict, new: dict) -> None:
    print(f"  {'stage':<20} {'BASE':>9} {'IQR':>8} {'NEW':>9} {'IQR':>8} {'ratio':>7}")
    for name in [*base["stages"], "step"]:
        b = base["median_ms"] if name == "step" else base["stages"].get(name)
        n = new["median_ms"] if name == "step" else new["stages"].get(name)
        bi = base["iqr_ms"] if name == "step" else base["stage_stats"].get(name, {}).get("iqr_ms")
        ni = new["iqr_ms"] if name == "step" else new["stage_stats"].get(name, {}).get("iqr_ms")
        ratio = f"{n / b:.2f}" if b and n is not None else "-"
        print(f"  {name:<20} {b!s:>9} {bi!s:>8} {n!s:>9} {ni!s:>8} {ratio:>7}")


def write_json(path: str, data: dict) -> None:
    """Writes `data` to a temporary file beside `path`, then renames it over `path`."""
    temporary = f"{path}.tmp"
    with open(temporary, "w", encoding="utf-8") as handle:
        json.dump(data, handle, indent=1)
    os.replace(temporary, path)


def main() -> int:
    if len(sys.argv) < 5:
        print(__doc__, file=sys.stderr)
        return 2
    out, commits, scenes = sys.argv[1], {"base": sys.argv[2], "new": sys.argv[3]}, sys.argv[4:]
    command = flipbench_command()
    for scene in scenes:
        pooled = {}
        for label in ("base", "new"):
            paths = sorted(glob.glob(os.path.join(out, "json", f"{scene}.{label}.*.json")))
            if not paths:
                print(f"interleaved_summary: no runs of {scene} ({label}) in {out}/json", file=sys.stderr)
                return 2
            pooled[label] = pool(paths, commits[label])
            write_json(os.path.join(out, f"{scene}.{label}.json"), pooled[label])
        print(f"\n== {scene}: run medians (ms) base {pooled['base']['run_medians_ms']}, "
              f"new {pooled['new']['run_medians_ms']}")
        base_path, new_path = (os.path.join(out, f"{scene}.{label}.json") for label in ("base", "new"))
        compare = [*command, "bench", "--compare", base_path, new_path] if command else None
        if compare and subprocess.run(compare, check=False).returncode == 0:
            continue
        if pooled["base"]["particles"] != pooled["new"]["particles"]:  # a seeding change: compare refuses
            print(f"  particles: base {pooled['base']['particles']}, new {pooled['new']['particles']}; "
                  "the ratios below compare different scenes (per particle: divide by the count ratio "
                  f"{pooled['new']['particles'] / pooled['base']['particles']:.4f})")
        print_table(pooled["base"], pooled["new"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
