"""Run-folder files, each written atomically: a temp file in the same folder, then os.replace.

No file is ever half-written under its final name, so an interrupted run
leaves only complete files (and perhaps a `.NAME.tmp-*` leftover). Formats:
particles as VTK UnstructuredGrid point clouds (`.vtu`, via meshio), grid
cell fields as VTK ImageData (`.vti`, written here: meshio cannot), a
ParaView `.pvd` time series tying them together, CSV via pandas, JSON.
docs/run-folder.md documents the folder.
"""

from __future__ import annotations

import base64
import contextlib
import json
import math
import os
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from .fault_points import pause

# --------------------------------------------------------------------------- atomic writes


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temp path beside `path`; on success it replaces `path`, on error it is removed."""
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{final.name}.tmp-", dir=final.parent)
    os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600; a written file gets the mode open() would give
    os.close(fd)
    try:
        yield Path(tmp)
        pause("rename")  # written in full under the temporary name, not yet under its own
        os.replace(tmp, final)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _umask() -> int:
    """The process umask (read from /proc where possible: setting it to read it is not thread-safe)."""
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text(path: str | os.PathLike, text: str) -> None:
    write_bytes(path, text.encode("utf-8"))


def json_safe(value: Any) -> Any:
    """Replace NaN/Inf by None (JSON has no NaN) and numpy scalars/arrays by Python values."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: str | os.PathLike, data: Any) -> None:
    write_text(path, json.dumps(json_safe(data), indent=2, sort_keys=False, allow_nan=False) + "\n")


def write_csv(path: str | os.PathLike, frame: Any) -> None:
    """Write a pandas DataFrame (or a list of row dicts) as CSV; NaN is written as an empty field."""
    import pandas as pd

    if not isinstance(frame, pd.DataFrame):
        frame = pd.DataFrame(frame)
    with atomic_path(path) as tmp:
        frame.to_csv(tmp, index=False, float_format="%.9g")


# --------------------------------------------------------------------------- VTK


def write_particles_vtu(path: str | os.PathLike, positions: np.ndarray,
                        point_data: dict[str, np.ndarray]) -> None:
    """A point cloud (one VTK vertex per particle) with per-particle arrays, via meshio.

    Uncompressed: particle coordinates barely compress, and zlib made writing ~15x slower.
    """
    import meshio

    points = np.asarray(positions, dtype=np.float32).reshape(-1, 3)
    cells = [("vertex", np.arange(len(points), dtype=np.int64).reshape(-1, 1))]
    mesh = meshio.Mesh(points, cells, point_data={k: np.asarray(v) for k, v in point_data.items()})
    with atomic_path(path) as tmp:
        meshio.write(tmp, mesh, file_format="vtu", compression=None)


_VTK_TYPES = {
    np.dtype(np.float32): "Float32", np.dtype(np.float64): "Float64",
    np.dtype(np.uint8): "UInt8", np.dtype(np.int32): "Int32", np.dtype(np.int64): "Int64",
}
_NUMPY_TYPES = {name: dtype for dtype, name in _VTK_TYPES.items()}


def _vtk_array(field: np.ndarray, shape: tuple[int, int, int]) -> tuple[np.ndarray, int]:
    """Flatten a (nx, ny, nz[, c]) cell field x-fastest, as VTK orders cells; return it and c."""
    field = np.asarray(field)
    if field.dtype not in _VTK_TYPES:
        field = field.astype(np.float64)
    components = 1 if field.ndim == 3 else field.shape[3]
    field = field.reshape(*shape, components)
    flat = field.transpose(2, 1, 0, 3).reshape(-1, components)  # k slowest, i fastest
    return np.ascontiguousarray(flat).astype(field.dtype.newbyteorder("<")), components


def write_image_vti(path: str | os.PathLike, cell_data: dict[str, np.ndarray],
                    spacing: float, origin: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
    """VTK XML ImageData with cell data, inline base64 binary (UInt64 size header, uncompressed)."""
    first = np.asarray(next(iter(cell_data.values())))
    shape = tuple(int(n) for n in first.shape[:3])
    extent = f"0 {shape[0]} 0 {shape[1]} 0 {shape[2]}"
    root = ET.Element("VTKFile", type="ImageData", version="1.0", byte_order="LittleEndian",
                      header_type="UInt64")
    image = ET.SubElement(root, "ImageData", WholeExtent=extent,
                          Origin=" ".join(f"{o:.9g}" for o in origin),
                          Spacing=" ".join([f"{spacing:.9g}"] * 3))
    piece = ET.SubElement(image, "Piece", Extent=extent)
    cells = ET.SubElement(piece, "CellData")
    for name, field in cell_data.items():
        flat, components = _vtk_array(field, shape)
        raw = flat.tobytes()
        array = ET.SubElement(cells, "DataArray", type=_VTK_TYPES[flat.dtype.newbyteorder("=")],
                              Name=name, NumberOfComponents=str(components), format="binary")
        array.text = base64.b64encode(np.uint64(len(raw)).tobytes() + raw).decode("ascii")
    ET.SubElement(piece, "PointData")
    write_bytes(path, b'<?xml version="1.0"?>\n' + ET.tostring(root) + b"\n")


class VtkReadError(ValueError):
    """A .vti file that is not what write_image_vti writes (truncated, edited, another format)."""


def read_image_vti(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], float, tuple[float, ...]]:
    """Read what `write_image_vti` writes: (cell fields shaped (nx, ny, nz[, c]), spacing, origin)."""
    if not Path(path).is_file():
        raise VtkReadError(f"{path}: not a file")
    try:
        return _read_image_vti(path)
    except (ET.ParseError, ValueError, KeyError, TypeError, AttributeError, IndexError) as exc:
        raise VtkReadError(f"{path}: not a readable VTK ImageData file ({' '.join(str(exc).split())})") from None


def _read_image_vti(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], float, tuple[float, ...]]:
    root = ET.parse(path).getroot()
    image = root.find("ImageData")
    bounds = [int(v) for v in image.get("WholeExtent").split()]
    shape = (bounds[1] - bounds[0], bounds[3] - bounds[2], bounds[5] - bounds[4])
    spacing = float(image.get("Spacing").split()[0])
    origin = tuple(float(v) for v in image.get("Origin").split())
    fields = {}
    for array in image.find("Piece").find("CellData").findall("DataArray"):
        dtype = np.dtype(_NUMPY_TYPES[array.get("type")]).newbyteorder("<")
        components = int(array.get("NumberOfComponents", "1"))
        if array.get("format") == "ascii":
            flat = np.array(array.text.split(), dtype=dtype)
        else:
            blob = base64.b64decode(array.text.strip())
            size = int(np.frombuffer(blob[:8], dtype="<u8")[0])
            flat = np.frombuffer(blob[8:8 + size], dtype=dtype)
        field = flat.reshape(shape[2], shape[1], shape[0], components).transpose(2, 1, 0, 3)
        fields[array.get("Name")] = field[..., 0] if components == 1 else field
    return fields, spacing, origin


class PvdSeries:
    """A ParaView .pvd collection, rewritten (atomically) after every added output time.

    Each output time is one named multi-block file (`output_NNNNN.vtm`: blocks
    `particles` and `grid`), so ParaView and pyvista show the parts by name
    (`pv.read("series.pvd")[0]["particles"]`); pyvista names the parts of a
    bare .pvd only Block-00, Block-01. The entries are kept as encoded lines,
    so a rewrite costs one write of the file and no XML building.
    """

    HEAD = b'<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n<Collection>\n'
    TAIL = b"</Collection>\n</VTKFile>\n"

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.entries: list[tuple[float, int, str]] = []  # (time, part, file relative to the .pvd)
        self._lines: list[bytes] = []

    def add(self, time: float, files: list[str], write: bool = True, names: list[str] | None = None,
            index: int | None = None) -> None:
        """Add one output time; with `names`, its files become the named blocks of output_<index>.vtm."""
        if names is not None:
            vtm = f"output_{(len({t for t, _, _ in self.entries}) if index is None else index):05d}.vtm"
            write_vtm(self.path.parent / vtm, dict(zip(names, files)))
            files = [vtm]
        for part, name in enumerate(files):
            self.entries.append((float(time), part, name))
            entry = ET.Element("DataSet", timestep=f"{float(time):.9g}", group="", part=str(part), file=name)
            self._lines.append(ET.tostring(entry) + b"\n")
        if write:
            self.write()

    def write(self) -> None:
        if self.entries:
            write_bytes(self.path, self.HEAD + b"".join(self._lines) + self.TAIL)


def write_vtm(path: str | os.PathLike, blocks: dict[str, str]) -> None:
    """A VTK multi-block file whose named blocks are the given files (relative to it)."""
    root = ET.Element("VTKFile", type="vtkMultiBlockDataSet", version="1.0", byte_order="LittleEndian")
    multi = ET.SubElement(root, "vtkMultiBlockDataSet")
    for index, (name, file) in enumerate(blocks.items()):
        ET.SubElement(multi, "DataSet", index=str(index), name=name, file=file)
    write_bytes(path, b'<?xml version="1.0"?>\n' + ET.tostring(root) + b"\n")


def read_vtm(path: str | os.PathLike) -> dict[str, str]:
    """Block name -> file of a .vtm written by write_vtm."""
    root = ET.parse(path).getroot()
    return {d.get("name"): d.get("file") for d in root.find("vtkMultiBlockDataSet").findall("DataSet")}


def read_pvd(path: str | os.PathLike) -> list[tuple[float, int, str]]:
    """(time, part, file) entries of a .pvd written by PvdSeries; a .vtm entry gives one per block."""
    root = ET.parse(path).getroot()
    entries = []
    for d in root.find("Collection").findall("DataSet"):
        time, file = float(d.get("timestep")), d.get("file")
        if file.endswith(".vtm"):
            entries += [(time, part, name) for part, name in enumerate(read_vtm(Path(path).parent / file).values())]
        else:
            entries.append((time, int(d.get("part")), file))
    return entries
