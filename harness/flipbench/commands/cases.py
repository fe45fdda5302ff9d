"""`flipbench cases`: list the case library with one-line descriptions."""

from __future__ import annotations

from pathlib import Path

from .. import paths
from ..cases import CaseError, find_cases, load_case


def default_case_root() -> Path:
    """The library's `cases/` folder (flipbench.paths)."""
    return paths.cases_dir()


def register(sub) -> None:
    p = sub.add_parser("cases", help="list the case library", description=__doc__)
    p.add_argument("--root", default=None, help="case folder (default: the library's cases/)")
    p.set_defaults(handler=run)


def run(args) -> int:
    root = Path(args.root) if args.root else default_case_root()
    rows = []
    for path in find_cases(root):
        rel = path.parent.relative_to(root)
        try:
            case = load_case(path).case
            rows.append((str(rel), case.description))
        except CaseError as exc:
            rows.append((str(rel), f"INVALID: {exc.issues[0].message}"))
    width = max((len(r[0]) for r in rows), default=0)
    for name, description in rows:
        print(f"{name:<{width}}  {description}")
    return 0
