"""Nothing hangs (issue 17 points 6-8, 10): each input that used to block, eat memory or crash
ends within 10 s of CPU time (and a 60 s wall limit, which catches a process blocked on a FIFO)
with exit 2 and one line, under a 2 GiB address-space cap; Ctrl-C and SIGTERM end a run as
`interrupted`. The `robustness` tier (tox -e robustness)."""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.robustness

ROOT = Path(__file__).resolve().parents[1]
DAM = ROOT / "cases" / "dam_break_2d"
CAP = 2 * 2**30
#: 9 aliases of 9: 387 million values from ~400 characters.
BOMB = "[" + ",".join(["&a [1,1,1,1,1,1,1,1,1]"] + [
    f"&{chr(98 + i)} [" + ",".join([f"*{chr(97 + i)}"] * 9) + "]" for i in range(8)]) + "]"


def _capped() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (CAP, CAP))


#: A blocked process uses no CPU: the wall limit catches it. It is generous because on the
#: shared 2-core CI machine a bare `flipbench check` can wait ~10 s for a core.
WALL_LIMIT_S = 60


def _flipbench(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """Run the CLI capped at 2 GiB; `.seconds` is the CPU time it used (user + system)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    done = subprocess.run([sys.executable, "-m", "flipbench.cli", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=WALL_LIMIT_S, preexec_fn=_capped, check=False)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    done.seconds = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return done


def _inputs(tmp: Path) -> dict[str, list[str]]:
    fifo = tmp / "fifo" / "case.yaml"
    fifo.parent.mkdir()
    os.mkfifo(fifo)
    return {
        "set_alias_bomb": ["check", str(DAM), "--set", f"description={BOMB}"],
        "set_long_value": ["check", str(DAM), "--set", "description=" + "x" * 100_000],
        "case_is_a_fifo": ["run", str(fifo), "--out", str(tmp / "o")],
        "case_is_dev_zero": ["run", "/dev/zero", "--out", str(tmp / "o")],
        "case_is_dev_urandom": ["check", "/dev/urandom"],
        "output_every_tiny": ["run", str(DAM), "--out", str(tmp / "o"), "--set", "time.output_every=1e-9"],
        "viscosity_substeps": ["run", str(DAM), "--out", str(tmp / "o"), "--set", "physics.viscosity=100",
                               "--set", "effects=[gravity,pressure,viscosity]",
                               "--set", "viscosity_solver.method=explicit"],
        "threads_huge": ["run", str(DAM), "--solver", "cpp", "--out", str(tmp / "o"), "--threads", "100000"],
        "threads_2_31": ["run", str(DAM), "--solver", "cpp", "--out", str(tmp / "o"), "--threads", str(2**31)],
        "memory_guard": ["run", str(DAM), "--solver", "python", "--out", str(tmp / "o"),
                         "--set", "domain.refine=6"],
        "memory_limit_abc": ["check", str(DAM)],
    }


def test_each_bad_input_ends_within_10_s_with_exit_2_under_a_2_gib_cap(tmp_path, monkeypatch):
    results = {}
    for name, args in _inputs(tmp_path).items():
        if name == "memory_limit_abc":
            monkeypatch.setenv("FLIPBENCH_MEMORY_LIMIT", "abc")
        done = _flipbench(args, tmp_path)
        monkeypatch.delenv("FLIPBENCH_MEMORY_LIMIT", raising=False)
        lines = done.stderr.strip().splitlines()
        results[name] = (done.returncode, round(done.seconds, 1), lines[:1])
        assert done.returncode == 2, (name, done.stderr[-1500:])
        assert done.seconds < 10, (name, done.seconds)
        assert len(lines) == 1 and "Traceback" not in done.stderr, (name, done.stderr[-1500:])
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").rglob("summary.json"))
    print(json.dumps(results, indent=1))


@pytest.mark.parametrize("signum, why", [(signal.SIGINT, "Ctrl-C"), (signal.SIGTERM, "SIGTERM")])
@pytest.mark.parametrize("solver", ["cpp", "python"])
def test_a_signal_ends_a_run_as_interrupted_within_10_s(tmp_path, signum, why, solver, ctrl_c_reaches_children):
    folder = tmp_path / "o" / "dam_break_2d" / solver
    proc = subprocess.Popen([sys.executable, "-m", "flipbench.cli", "run", str(DAM), "--solver", solver,
                             "--out", str(tmp_path / "o"), "--threads", "1", "--set", "time.end=5"],
                            cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (folder / "metrics.csv").is_file() or len((folder / "metrics.csv").read_text().splitlines()) < 3:
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()[-2000:]
        time.sleep(0.05)
    running = json.loads((folder / "summary.json").read_text())
    assert running["status"] == "running" and running["sim_time"] < 5  # the signal lands mid-run
    sent = time.monotonic()
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=WALL_LIMIT_S)
    took = time.monotonic() - sent
    assert proc.returncode == 2 and "Traceback" not in err, err[-2000:]
    assert took < 10, took
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["status"] == "interrupted" and why.split()[0].lower() in summary["error"].lower()
    assert summary["sim_time"] < 5  # it stopped the run: the case runs to 5 s
