"""A scan over the verbs that read files, with every file they read corrupted (issue 17 point 10):
null, [], wrong types, truncated, a directory, a FIFO. Every call must end with exit 0, 1 or 2,
never a traceback, and never the CLI's last-resort "internal error" line (which would mean an
unhandled root cause). The `robustness` tier (tox -e robustness).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
from collections.abc import Callable
from pathlib import Path

import pytest
from conftest import DAM_BREAK_2D, SMALL_DAM, fake_factory
from flipbench import gate, gate_runs, runner
from flipbench.cases import load_case
from flipbench.cli import main

pytestmark = pytest.mark.robustness

ENTRY = "stress_single_particle"


def _wrong_types(path: Path) -> bytes:
    """The file's own keys/columns with values of the wrong type."""
    text = path.read_text(encoding="utf-8")
    if path.suffix == ".json":
        data = json.loads(text)
        if isinstance(data, dict):
            return json.dumps({k: ({} if isinstance(v, (int, float, str)) else "x") for k, v in data.items()}).encode()
        return b'{"a": 1}'
    if path.suffix == ".csv":
        header = text.splitlines()[0]
        return (header + "\n" + ",".join("x" for _ in header.split(",")) + "\n").encode()
    if path.suffix in (".yaml", ".yml"):
        return b"schema: [1]\nname: {a: 1}\ndomain: 5\n"
    return b"<VTKFile><ImageData WholeExtent='a b'><Piece/></ImageData></VTKFile>"


CORRUPTIONS: dict[str, Callable[[Path], bytes | str]] = {
    "null": lambda p: b"null\n",
    "empty_list": lambda p: b"[]\n",
    "wrong_types": _wrong_types,
    "truncated": lambda p: p.read_bytes()[: max(1, len(p.read_bytes()) // 2)],
    "empty": lambda p: b"",
    "directory": lambda p: "directory",
    "fifo": lambda p: "fifo",
}


def _corrupt(path: Path, how: str) -> None:
    made = CORRUPTIONS[how](path)
    if path.is_dir():
        shutil.rmtree(path)
    elif path.exists():
        path.unlink()
    if made == "directory":
        path.mkdir()
    elif made == "fifo":
        os.mkfifo(path)
    else:
        path.write_bytes(made)


class _Hung(Exception):
    pass


def _call(args: list[str], capsys) -> tuple[int, str]:
    def alarm(signum, frame):
        raise _Hung

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(60)
    try:
        code = main(args)
    except _Hung:
        code = -1
    except SystemExit as exc:  # argparse usage errors
        code = exc.code
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    captured = capsys.readouterr()
    return code, captured.err


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    """One run folder (dam break, fake solver, VTK on), a gate results folder and a baseline."""
    root = tmp_path_factory.mktemp("pristine")
    run = runner.run_case(load_case(DAM_BREAK_2D, SMALL_DAM), "python", root / "runs",
                          solver_factory=fake_factory).folder
    (entry,), _ = gate_runs.select([ENTRY])
    for solver in gate.SOLVERS:
        runner.run_case(entry.load(), solver, root / "gate", solver_factory=fake_factory)
    assert main(["gate", "--only", ENTRY, "--results", str(root / "gate"), "--baseline",
                 str(root / "baselines"), "--update"]) == 0
    (root / "timing.json").write_text(json.dumps({"pairs": {}}))
    return {"run": run, "gate": root / "gate", "baselines": root / "baselines", "root": root}


def _targets(p: dict, work: Path) -> list[tuple[str, Path, list[str]]]:
    """(label, file to corrupt, argv) for every file each verb reads, on a fresh copy."""
    run = work / "runs" / "dam_break_2d" / "python"
    shutil.copytree(p["run"], run)
    other = work / "other"
    shutil.copytree(p["run"], other)
    shutil.copytree(p["gate"], work / "gate")
    shutil.copytree(p["baselines"], work / "baselines")
    case = work / "case" / "case.yaml"
    case.parent.mkdir()
    shutil.copy(DAM_BREAK_2D, case)
    sets = [a for s in SMALL_DAM for a in ("--set", s)]
    compare = ["compare", str(run), str(other), "--out", str(work / "cmp")]
    validate = ["validate", str(DAM_BREAK_2D), "--solver", "python", "--run", str(run), *sets]
    gate_args = ["gate", "--only", ENTRY, "--results", str(work / "gate"), "--baseline", str(work / "baselines")]
    g = work / "gate" / ENTRY / "cpp"
    targets = []
    for name in ("summary.json", "case.json", "metrics.csv", "steps.csv", "series.pvd", "grid_00001.vti"):
        targets.append((f"compare:{name}", run / name, compare))
        targets.append((f"validate:{name}", run / name, validate))
    for name in ("summary.json", "case.json", "metrics.csv", "steps.csv"):
        targets.append((f"gate:{name}", g / name, gate_args))
    targets.append(("gate:baseline", work / "baselines" / f"{ENTRY}.json", gate_args))
    targets.append(("check:case.yaml", case, ["check", str(case)]))
    targets.append(("run:case.yaml", case, ["run", str(case), "--out", str(work / "o"), *sets]))
    return targets


def test_every_verb_on_every_corrupted_file_exits_0_1_or_2_in_one_line(pristine, tmp_path, capsys):
    """Also: each verb really reads each file it is scanned on, i.e. some corruption of it changes
    the verb's exit code or message from the pristine call's (a file it never read would pass
    every corruption untested)."""
    bad, counts, unread = [], {0: 0, 1: 0, 2: 0}, []
    labels = [label for label, _, _ in _targets(pristine, tmp_path / "probe")]
    for index, label in enumerate(labels):
        pristine_work = tmp_path / f"w{index}_pristine"
        _, _, args = _targets(pristine, pristine_work)[index]
        pristine_code, pristine_err = _call(args, capsys)
        pristine_err = pristine_err.replace(str(pristine_work), "")  # each call has its own folder
        shutil.rmtree(pristine_work, ignore_errors=True)
        changed = 0
        for how in CORRUPTIONS:
            work = tmp_path / f"w{index}_{how}"
            _, target, args = _targets(pristine, work)[index]
            _corrupt(target, how)
            code, err = _call(args, capsys)
            if code not in (0, 1, 2) or "Traceback" in err or "internal error" in err:
                bad.append(f"{label} {how}: exit {code}: {err.strip()[-300:]}")
            else:
                counts[code] += 1
            changed += (code, err.replace(str(work), "")) != (pristine_code, pristine_err)
            shutil.rmtree(work, ignore_errors=True)
        if not changed:
            unread.append(label)
    print(f"corrupted-file scan: {sum(counts.values())} calls fine {counts}, {len(bad)} bad, "
          f"{len(labels) - len(unread)} of {len(labels)} files shown to be read")
    assert not bad, "\n".join(bad)
    assert not unread, f"no corruption changed the outcome, so these files are never read: {unread}"
