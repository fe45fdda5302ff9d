"""Where a result came from: commit, machine, compiler, library versions, time.

`collect(threads=...)` returns one JSON-ready dict; run summaries, benchmarks
and reports all embed it so that every number names its machine and commit.
Every probe degrades to None (never raises): a missing git, a C++ module
without `build_info()`, or a missing library is recorded, not fatal.
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import re
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

from . import paths

#: Distributions whose versions every record lists (None when not installed).
LIBRARIES = (
    "flipbench", "numpy", "scipy", "pandas", "pydantic", "pyyaml", "meshio", "rich",
    "matplotlib", "pyvista", "vtk", "jax", "jaxlib", "jax-cfd", "nanobind", "dask",
)


def _repo_root() -> Path:
    """The project folder (flipbench.paths): the checkout whose commit is recorded."""
    return paths.project_root()


def _git(*args: str, cwd: Path) -> str | None:
    try:
        done = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True,
                              timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def git_info(root: Path | None = None) -> dict[str, Any]:
    """{commit, dirty, branch}; dirty means tracked files differ from the commit."""
    root = root or _repo_root()
    commit = _git("rev-parse", "HEAD", cwd=root)
    status = _git("status", "--porcelain", "--untracked-files=no", cwd=root)
    return {
        "commit": commit,
        "dirty": None if status is None else bool(status),
        "branch": _git("rev-parse", "--abbrev-ref", "HEAD", cwd=root),
    }


def _cpu_model() -> str | None:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or None


def _memory_bytes() -> int | None:
    try:
        with open("/proc/meminfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("MemTotal:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def machine_info(threads: int | None = None) -> dict[str, Any]:
    """CPU model, logical cores (all, and usable by this process), threads used, memory, OS,
    and what timings depend on besides the code: the load average when this was collected and
    the OpenMP wait settings in effect (the harness sets OMP_WAIT_POLICY=passive unless the
    user set it; a spinning policy is faster on an idle machine and much slower on a busy one)."""
    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = os.cpu_count()
    return {
        "cpu": _cpu_model(),
        "arch": platform.machine(),
        "cores": os.cpu_count(),
        "cores_usable": usable,
        "threads": threads,
        "memory_bytes": _memory_bytes(),
        "os": platform.platform(),
        "hostname": platform.node(),
        "load_average": _load_average(),
        "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY"),
        "gomp_spincount": os.environ.get("GOMP_SPINCOUNT"),
    }


def _load_average() -> list[float] | None:
    """The 1, 5 and 15 minute load averages (None where the OS has none)."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):
        return None


def _cmake_value(cache: str, key: str) -> str | None:
    match = re.search(rf"^{re.escape(key)}:[A-Z]+=(.*)$", cache, re.MULTILINE)
    return match.group(1).strip() if match else None


def cmake_build_info(root: Path | None = None) -> dict[str, Any] | None:
    """Compiler and flags from the CMake cache of the newest build of the module under build/.

    A fallback for a module without build_info(): the cache gives the global
    flags of the build type, not per-target options (e.g. -fopenmp, -march).
    """
    root = root or _repo_root()
    built = sorted(root.glob("build/*/_core*.so"), key=lambda p: p.stat().st_mtime)
    if not built or not (built[-1].parent / "CMakeCache.txt").is_file():
        return None
    folder = built[-1].parent
    cache = (folder / "CMakeCache.txt").read_text(encoding="utf-8", errors="replace")
    build_type = _cmake_value(cache, "CMAKE_BUILD_TYPE") or ""
    flags = " ".join(f for f in (_cmake_value(cache, "CMAKE_CXX_FLAGS"),
                                 _cmake_value(cache, f"CMAKE_CXX_FLAGS_{build_type.upper()}")) if f)
    info = {"source": str(folder / "CMakeCache.txt"), "compiler": _cmake_value(cache, "CMAKE_CXX_COMPILER"),
            "build_type": build_type, "flags": flags}
    for probe in folder.glob("CMakeFiles/*/CMakeCXXCompiler.cmake"):
        text = probe.read_text(encoding="utf-8", errors="replace")
        ident = re.search(r'set\(CMAKE_CXX_COMPILER_ID "([^"]*)"\)', text)
        version = re.search(r'set\(CMAKE_CXX_COMPILER_VERSION "([^"]*)"\)', text)
        info["compiler_id"] = ident.group(1) if ident else None
        info["compiler_version"] = version.group(1) if version else None
        break
    return info


def build_info() -> dict[str, Any]:
    """Compiler and flags of the C++ module: `flipbench._core.build_info()` when it has one,
    else the CMake cache of its build (see cmake_build_info)."""
    try:
        from .cpp_solver import _core_module  # sets the OpenMP wait policy before loading

        _core = _core_module()
    except ImportError as exc:
        return {"available": False, "reason": f"flipbench._core not importable: {exc}"}
    info: dict[str, Any] = {"available": True}
    if hasattr(_core, "version"):
        try:
            info["core_version"] = str(_core.version())
        except Exception as exc:  # noqa: BLE001 - a broken probe must not break a run
            info["core_version"] = f"version() failed: {exc}"
    if hasattr(_core, "build_info"):
        try:
            info.update(dict(_core.build_info()))
        except Exception as exc:  # noqa: BLE001 - a broken probe must not break a run
            info["reason"] = f"build_info() failed: {exc}"
    else:
        info["reason"] = "flipbench._core has no build_info(); flags read from the CMake cache"
        info.update(cmake_build_info() or {"reason": "flipbench._core has no build_info(), no CMake cache found"})
    return info


def library_versions(names: tuple[str, ...] = LIBRARIES) -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def python_info() -> dict[str, str]:
    return {"version": platform.python_version(), "implementation": platform.python_implementation(),
            "executable": sys.executable}


def timestamp() -> str:
    """Now, UTC, ISO 8601 to the second."""
    return _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()


def collect(threads: int | None = None) -> dict[str, Any]:
    """Everything above in one dict: git, machine, compiler, libraries, python, timestamp.

    The compiler comes first: build_info() loads the C++ module, which sets the OpenMP wait
    policy the machine record then reports (cpp_solver.OMP_WAIT_POLICY unless the user set one)."""
    compiler = build_info()
    return {
        "git": git_info(),
        "machine": machine_info(threads),
        "compiler": compiler,
        "libraries": library_versions(),
        "python": python_info(),
        "timestamp": timestamp(),
    }
