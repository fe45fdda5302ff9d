"""The sweep point cache (OUT/points/<key>.json) and the work folders points run in (OUT/work/).

A point's key hashes the resolved case, the solver and its version, the
overrides and the threads, so a re-run or an interrupted sweep runs only
what is missing; work folders of killed sweeps are removed by owner pid.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from pathlib import Path

from . import output
from .cases import load_case
from .fault_points import pause
from .solver_api import solver_version
from .sweep_file import Point

#: Version of the point protocol (what run_point measures); part of the cache key.
POINT_PROTOCOL = 2  # 2: volume = mass / mean density, new columns rho_mean and volume_error


# --------------------------------------------------------------------------- cache


def cache_key(point: Point, case_hash: str, version: str) -> str:
    payload = json.dumps({"protocol": POINT_PROTOCOL, "case_hash": case_hash, "solver": point.solver,
                          "solver_version": version, "overrides": list(point.overrides),
                          "threads": point.threads}, sort_keys=True)
    return hashlib.sha256(payload.encode()).hexdigest()[:24]


@dataclass
class PlannedPoint:
    point: Point
    key: str
    case_hash: str
    solver_version: str


def plan_point(point: Point, versions: Callable[[str], str], known: dict[str, str]) -> PlannedPoint:
    """Validate one point's case (raises CaseError) and key it."""
    loaded = load_case(point.case, list(point.overrides))
    if point.solver not in known:
        known[point.solver] = versions(point.solver)
    version = known[point.solver]
    return PlannedPoint(point, cache_key(point, loaded.hash, version), loaded.hash, version)


def plan(points: Iterable[Point], versions: Callable[[str], str] = solver_version) -> list[PlannedPoint]:
    """Validate every point's case and key it (small sweeps; run_points plans lazily)."""
    known: dict[str, str] = {}
    return [plan_point(p, versions, known) for p in points]


def _cache_file(out: Path, key: str) -> Path:
    return out / "points" / f"{key}.json"


def read_cached(out: Path, key: str) -> dict | None:
    """A cached record, or None when missing or unusable (it is then re-run)."""
    try:
        record = json.loads(_cache_file(out, key).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None  # a missing, unreadable or (impossible with atomic writes, but) torn file is re-run
    ok = isinstance(record, dict) and record.get("key") == key and isinstance(record.get("result"), dict) \
        and isinstance(record.get("point"), dict)
    return record if ok else None  # [] or {} or another point's record: not this point's result


def store_result(out: Path, planned: PlannedPoint, result: dict) -> dict:
    record = {"key": planned.key, "case_hash": planned.case_hash, "solver_version": planned.solver_version,
              "point": asdict(planned.point), "result": result}
    output.write_json(_cache_file(out, planned.key), record)
    pause("point_stored")  # the tests kill a sweep here: this point is cached, later ones are not
    return record


# --------------------------------------------------------------------------- point work folders


def work_root(out: Path) -> Path:
    """Where point runs write while they run: OUT/work/, never outside OUT."""
    return out / "work"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_stale_work(out: Path) -> int:
    """Remove point folders left by killed sweeps (their owner pid is gone); return how many."""
    removed = 0
    root = work_root(out)
    if not root.is_dir():
        return 0
    for entry in root.iterdir():
        parts = entry.name.split("-")
        if len(parts) >= 2 and parts[0] == "point" and parts[1].isdigit() and not _pid_alive(int(parts[1])):
            shutil.rmtree(entry, ignore_errors=True)
            removed += 1
    return removed
