"""Who owns a run folder, how it is replaced, its appended tables, and how readers trust it.

A writer takes the folder with an OS file lock (`flock`) on `DIR/<case>/.<solver>.lock`,
held for the whole run and released by the kernel however the process ends;
a second writer is refused ("in use by pid N"). The lock file lives beside
the folder, not in it, so `--overwrite` can rename the old folder aside
(`.<solver>.old-*`, atomic) and delete it there: a kill during the delete
leaves a hidden leftover that the next writer removes, never a half-deleted
run under the folder's name.

Tables are appended once per output (never rewritten), and summary.json,
replaced atomically after them, records how many rows of each table
belong to the outputs it describes (`tables`). That record is the
commit: after a kill -9, rows past it are not part of the run and
`read_table` ignores them.

`inspect` is what every reader (compare, validate --run, gate --results)
calls: it refuses, with one line, a folder that is not a completed,
self-consistent run. A `running` summary whose lock nobody holds is a run
that was killed: it is reported as interrupted.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import os
import secrets
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from . import output
from .fault_points import pause

#: How long a writer retries a lock that a reader's probe may hold for a moment.
LOCK_RETRY_S = 0.5


class RunFolderError(Exception):
    """The run folder cannot be written or read as asked; one line, exit 2."""


class RunFolderExists(RunFolderError):
    """The run folder holds files and --overwrite was not given."""


class RunFolderInUse(RunFolderError):
    """Another live process holds the run folder's lock."""


class RunFolderBroken(RunFolderError):
    """A reader was given a folder that is not a completed, consistent run."""


def lock_path(folder: Path) -> Path:
    return folder.parent / f".{folder.name}.lock"


def _read_pid(fd: int) -> int | None:
    with contextlib.suppress(OSError, ValueError):
        return int(os.pread(fd, 32, 0).decode("ascii").strip() or "x")
    return None


class RunFolderLock:
    """The exclusive lock of one run folder, held until `release` (or process death)."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.fd: int | None = None

    def acquire(self) -> RunFolderLock:
        fd = os.open(lock_path(self.folder), os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        deadline = time.monotonic() + LOCK_RETRY_S
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    pid = _read_pid(fd)
                    os.close(fd)
                    who = f"pid {pid}" if pid else "another process"
                    raise RunFolderInUse(f"{self.folder} is in use by {who} (another run is writing "
                                         "it; wait for it or choose another --out)") from None
                time.sleep(0.01)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        self.fd = fd
        return self

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)  # closing the descriptor releases the flock
            self.fd = None


def lock_holder(folder: Path) -> int | None:
    """The pid holding `folder`'s lock (0 if unknown), or None when no live process holds it."""
    try:
        fd = os.open(lock_path(folder), os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        pid = _read_pid(fd)
        os.close(fd)
        return pid or 0
    os.close(fd)  # also drops the shared lock just taken
    return None


def _remove_aside(folder: Path) -> None:
    """Delete folders an earlier --overwrite renamed aside (its delete may have been killed)."""
    for old in folder.parent.glob(f".{folder.name}.old-*"):
        shutil.rmtree(old, ignore_errors=True)


def claim(folder: str | os.PathLike, overwrite: bool = False) -> RunFolderLock:
    """Lock `folder` and leave it empty and existing; the caller releases the lock at the end.

    Raises RunFolderInUse (another writer), RunFolderExists (a run is there and
    not `overwrite`) or RunFolderError (not a folder, a link, not writable).
    """
    folder = Path(folder)
    pause("claim")  # the tests line two writers up here, then race them for the lock
    try:
        if folder.is_symlink():
            raise RunFolderError(f"{folder} is a symbolic link; give --out a real folder")
        folder.parent.mkdir(parents=True, exist_ok=True)
        lock = RunFolderLock(folder).acquire()
    except RunFolderError:
        raise
    except OSError as exc:
        raise RunFolderError(f"cannot create the run folder {folder}: {os_reason(exc)}") from None
    try:
        _remove_aside(folder)
        if folder.is_symlink() or (folder.exists() and not folder.is_dir()):
            raise RunFolderError(f"{folder} exists and is not a folder")
        if folder.is_dir() and any(folder.iterdir()):
            if not overwrite:
                raise RunFolderExists(f"{folder} already holds a run (pass --overwrite to replace it)")
            aside = folder.parent / f".{folder.name}.old-{os.getpid()}-{secrets.token_hex(4)}"
            os.rename(folder, aside)  # atomic: the name now holds nothing, never half a run
            pause("aside")  # a kill from here on leaves a (half-)deleted aside, not a half-deleted run
            shutil.rmtree(aside, ignore_errors=True)
        folder.mkdir(exist_ok=True)
    except BaseException as exc:
        lock.release()
        if isinstance(exc, OSError):
            raise RunFolderError(f"cannot prepare the run folder {folder}: {os_reason(exc)}") from None
        raise
    pause("claimed")  # the lock is held: a second writer must be refused now
    return lock


def os_reason(exc: OSError) -> str:
    """An OSError as one short line: 'No space left on device: path'."""
    text = exc.strerror or errno.errorcode.get(exc.errno or 0, "") or str(exc)
    return f"{text}: {exc.filename}" if exc.filename else text


# --------------------------------------------------------------------------- appended tables


class AppendedCsv:
    """A CSV whose header is written once and whose rows are appended in one write per output."""

    def __init__(self, path: Path, columns: list[str]):
        self.path, self.columns = path, list(columns)
        header = (",".join(self.columns) + "\n").encode("utf-8")
        output.write_bytes(path, header)
        self.rows, self.bytes = 0, len(header)

    def append(self, rows: list[dict[str, Any]]) -> None:
        if not rows:
            return
        text = pd.DataFrame(rows, columns=self.columns).to_csv(
            None, index=False, header=False, float_format="%.9g", lineterminator="\n")
        data = text.encode("utf-8")
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CLOEXEC)
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
        finally:
            os.close(fd)
        self.rows += len(rows)
        self.bytes += len(data)

    def record(self) -> dict[str, int]:
        return {"rows": self.rows, "bytes": self.bytes}


def read_table(folder: Path, name: str, summary: dict[str, Any] | None = None) -> pd.DataFrame:
    """A table of a run folder, cut at what summary.json committed (rows of a killed output dropped)."""
    path = folder / name
    tables = summary.get("tables") if isinstance(summary, dict) else None
    committed = tables.get(name) if isinstance(tables, dict) else None
    rows = committed.get("rows") if isinstance(committed, dict) else None
    if not isinstance(rows, int) or isinstance(rows, bool) or rows < 0:
        return pd.read_csv(path)
    return pd.read_csv(path, nrows=rows)


# --------------------------------------------------------------------------- readers


@dataclass(frozen=True)
class RunInfo:
    folder: Path
    summary: dict[str, Any]
    case: dict[str, Any]  # case.json
    metrics: pd.DataFrame


def _read_json_object(path: Path, what: str) -> dict[str, Any]:
    if not path.is_file():
        raise RunFolderBroken(f"{path.parent}: not a run folder (no {path.name}, or it is not a file)")
    try:
        with open(path, "rb") as f:
            data = json.loads(f.read(64 * 2**20))
    except (OSError, ValueError) as exc:
        raise RunFolderBroken(f"{path}: unreadable {what}: {' '.join(str(exc).split())}") from None
    if not isinstance(data, dict):
        raise RunFolderBroken(f"{path}: not a {what} (expected a JSON object, got {type(data).__name__})")
    return data


def effective_status(folder: Path, summary: dict[str, Any]) -> str:
    """summary.json's status, with a `running` nobody is running reported as `interrupted`."""
    status = summary.get("status")
    if status == "running" and lock_holder(folder) is None:
        return "interrupted"
    return status if isinstance(status, str) else "unknown"


def _require_status(folder: Path, summary: dict[str, Any]) -> None:
    status = effective_status(folder, summary)
    if status == "completed":
        return
    if status == "running":
        raise RunFolderBroken(f"{folder}: the run is still going (pid {lock_holder(folder) or '?'})")
    if summary.get("status") == "running":
        raise RunFolderBroken(f"{folder}: the run was interrupted (killed while running: its "
                              "summary.json says running and no process holds its lock)")
    error = " ".join(str(summary.get("error") or "").split())[:200]
    raise RunFolderBroken(f"{folder}: the run did not complete (status {status}"
                          + (f": {error})" if error else ")"))


def _hash_of(case: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(case, sort_keys=True).encode()).hexdigest()


def _table(folder: Path, name: str, summary: dict[str, Any], columns: tuple[str, ...]) -> pd.DataFrame:
    committed = summary["tables"].get(name)
    if not isinstance(committed, dict) or not isinstance(committed.get("rows"), int):
        raise RunFolderBroken(f"{folder / name}: summary.json does not record this table")
    if not (folder / name).is_file():
        raise RunFolderBroken(f"{folder / name}: missing or not a file")
    try:
        frame = read_table(folder, name, summary)
    except (OSError, ValueError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise RunFolderBroken(f"{folder / name}: unreadable: {' '.join(str(exc).split())}") from None
    if len(frame) != committed["rows"]:
        raise RunFolderBroken(f"{folder / name}: {len(frame)} rows, but summary.json records "
                              f"{committed['rows']} (truncated or edited)")
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise RunFolderBroken(f"{folder / name}: missing columns {', '.join(missing)}")
    for column in columns if len(frame) else ():  # an empty table has no dtypes to check
        if not pd.api.types.is_numeric_dtype(frame[column]) or (
                column in ("time", "step") and frame[column].isna().any()):
            raise RunFolderBroken(f"{folder / name}: column {column} is not numeric or has empty values")
    return frame


def inspect(folder: str | os.PathLike) -> RunInfo:
    """A completed, self-consistent run folder, or RunFolderBroken saying what is wrong."""
    folder = Path(folder)
    if not folder.is_dir():
        raise RunFolderBroken(f"{folder}: not a run folder (no such folder)")
    summary = _read_json_object(folder / "summary.json", "summary.json")
    for key, kind in (("status", str), ("case_hash", str), ("outputs", int), ("steps", int),
                      ("tables", dict)):
        if not isinstance(summary.get(key), kind) or isinstance(summary.get(key), bool):
            raise RunFolderBroken(f"{folder / 'summary.json'}: no valid `{key}` (written by another "
                                  "flipbench version, or edited)")
    _require_status(folder, summary)
    case = _read_json_object(folder / "case.json", "case.json")
    if _hash_of(case) != summary["case_hash"]:
        raise RunFolderBroken(f"{folder}: case.json is not the case summary.json was written for "
                              "(a mixed or edited folder)")
    from .runner import METRICS_COLUMNS  # the runner owns the column list

    metrics = _table(folder, "metrics.csv", summary, ("time", "step", *METRICS_COLUMNS[2:-1]))
    if len(metrics) != summary["outputs"]:
        raise RunFolderBroken(f"{folder / 'metrics.csv'}: {len(metrics)} outputs, summary.json "
                              f"records {summary['outputs']}")
    steps = _table(folder, "steps.csv", summary, ("step", "time", "dt"))
    if len(steps) != summary["steps"]:
        raise RunFolderBroken(f"{folder / 'steps.csv'}: {len(steps)} steps, summary.json "
                              f"records {summary['steps']}")
    _check_series(folder)
    return RunInfo(folder, summary, case, metrics)


def _check_series(folder: Path) -> None:
    pvd = folder / "series.pvd"
    if not pvd.exists():
        return  # a run without VTK output has no series
    try:
        entries = output.read_pvd(pvd)
    except Exception as exc:  # noqa: BLE001 - any parse failure of an XML file is a broken folder
        raise RunFolderBroken(f"{pvd}: unreadable: {' '.join(str(exc).split())}") from None
    missing = [name for _, _, name in entries if not (folder / name).is_file()]
    if missing:
        raise RunFolderBroken(f"{pvd}: names {len(missing)} missing files (first: {missing[0]})")
