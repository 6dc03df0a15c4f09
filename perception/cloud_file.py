"""Point-cloud files: the one reader of .ply, .pcd, .xyz/.xyzn/.xyzrgb/.pts and .npy clouds.

Every command that takes a cloud file reads it here. A file is checked against itself:
the count its header promises (PLY vertices, PCD points, a .pts first line) must all be
there, a text file must end at a line end (a cut file otherwise loses its tail
silently), and nothing is padded. The points that come back must be usable: some, all
finite, and not a block of exact (0, 0, 0) rows, which is what a truncated or unfilled
file gives other readers.
"""

from __future__ import annotations

import io
import struct
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np

from perception.errors import CloudFileError

SUFFIXES: tuple[str, ...] = (".ply", ".pcd", ".xyz", ".xyzn", ".xyzrgb", ".pts", ".npy")
_TEXT_COLUMNS = {".xyz": (3, None), ".xyzn": (6, 6), ".xyzrgb": (6, 6), ".pts": (3, None)}  # (least, most)
_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2", "ushort": "u2",
    "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4", "float": "f4", "float32": "f4",
    "double": "f8", "float64": "f8",
}  # fmt: skip
_PLY_FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}


def read_cloud_file(path: str | Path) -> np.ndarray:
    """The (N, 3) float64 points of a point-cloud file, in the file's units.

    Raises `CloudFileError` naming the file and what is wrong: missing, unknown suffix,
    not that format, truncated, or holding no, non-finite or zero-padding points.
    """
    file = Path(path)
    name = repr(str(path))
    if not file.is_file():
        raise CloudFileError(f"point cloud file {name} does not exist")
    reader = _READERS.get(file.suffix.lower())
    if reader is None:
        raise CloudFileError(f"cannot read {name}: supported formats are {', '.join(SUFFIXES)}")
    try:
        data = file.read_bytes()
    except OSError as error:
        raise CloudFileError(f"point cloud file {name} cannot be read: {error}") from error
    points = reader(data, file.suffix.lower(), f"point cloud file {name}")
    return usable_points(points, f"point cloud file {name}")


def usable_points(points: np.ndarray, what: str) -> np.ndarray:
    """`points` (N, 3) as float64 if some, all finite and not zero padding; else `CloudFileError`."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise CloudFileError(f"{what} must hold (N, 3) points, got shape {points.shape}")
    n = len(points)
    if n == 0:
        raise CloudFileError(f"{what} holds no points")
    not_finite = int((~np.isfinite(points).all(axis=1)).sum())
    if not_finite:
        raise CloudFileError(f"{what}: {not_finite} of {n} points have NaN or infinite coordinates; drop them first")
    zeros = int((points == 0.0).all(axis=1).sum())
    if zeros > 1:  # one point may sit at the origin; many are the padding of a cut or unfilled file
        raise CloudFileError(
            f"{what}: {zeros} of {n} points are exactly (0, 0, 0), the padding of a truncated or unfilled "
            "file, not an object; drop them or rewrite the file"
        )
    return points


# --- .npy ---------------------------------------------------------------------------


def _read_npy(data: bytes, suffix: str, what: str) -> np.ndarray:
    if not data.startswith(b"\x93NUMPY"):
        raise CloudFileError(f"{what} is not a .npy file (it does not start with the .npy magic bytes)")
    try:
        array = np.load(io.BytesIO(data), allow_pickle=False)  # never unpickle: that can run code
    except ValueError as error:
        if "allow_pickle" in str(error):
            raise CloudFileError(f"{what} holds Python objects, not numbers; it is not loaded") from None
        raise CloudFileError(f"{what} is truncated or damaged: {error}") from None
    except (EOFError, OSError) as error:
        raise CloudFileError(f"{what} is truncated or damaged: {error}") from None
    if not (np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer)):
        raise CloudFileError(f"{what} holds {array.dtype} values; a cloud is real numbers")
    if array.ndim != 2 or array.shape[1] != 3:
        raise CloudFileError(f"{what} must hold an (N, 3) array of points, got shape {array.shape}")
    return array


# --- text: .xyz .xyzn .xyzrgb .pts ------------------------------------------------------


def _read_text(data: bytes, suffix: str, what: str) -> np.ndarray:
    least, most = _TEXT_COLUMNS[suffix]
    lines = _complete_lines(_decode(data, what), what)
    rows = [(i + 1, line.split()) for i, line in enumerate(lines) if line.strip() and not line.lstrip().startswith("#")]
    promised = None
    if suffix == ".pts" and rows and len(rows[0][1]) == 1:  # a .pts file may start with its point count
        promised = _count(rows[0][1][0], rows[0][0], what)
        rows = rows[1:]
    if promised is not None and promised != len(rows):
        raise CloudFileError(f"{what} says it holds {promised} points on its first line but holds {len(rows)}")
    if not rows:
        raise CloudFileError(f"{what} holds no points")
    width = len(rows[0][1])
    if width < least or (most is not None and width > most):
        allowed = f"{least}" if least == most else f"at least {least}"
        raise CloudFileError(f"{what}: line {rows[0][0]} has {width} values; a {suffix} line has {allowed}")
    for number, values in rows:
        if len(values) != width:
            raise CloudFileError(
                f"{what}: line {number} has {len(values)} values, the lines before it {width}: a cut or mixed file"
            )
    return _numbers([values[:3] for _, values in rows], [number for number, _ in rows], what)


def _decode(data: bytes, what: str) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise CloudFileError(f"{what} is not a text file (its format is text lines of numbers)") from None


def _complete_lines(text: str, what: str) -> list[str]:
    """The lines of `text`; a last line without its line end means the file was cut."""
    lines = text.split("\n")
    tail = lines.pop()
    if tail.strip():
        raise CloudFileError(f"{what} is truncated: its last line {tail[-40:]!r} has no line end")
    return lines


def _numbers(rows: list[list[str]], line_numbers: list[int], what: str) -> np.ndarray:
    try:
        return np.array(rows, dtype=np.float64).reshape(len(rows), -1)
    except ValueError:
        for number, values in zip(line_numbers, rows):
            for value in values:
                try:
                    float(value)
                except ValueError:
                    raise CloudFileError(f"{what}: line {number} holds {value!r}, not a number") from None
        raise


def _count(token: str, line: int, what: str) -> int:
    try:
        count = int(token)
    except ValueError:
        raise CloudFileError(f"{what}: line {line} holds {token!r}, not a point count") from None
    if count < 0:
        raise CloudFileError(f"{what}: line {line} gives a negative point count {count}")
    return count


# --- .ply -----------------------------------------------------------------------------


class _PlyElement(NamedTuple):
    name: str
    count: int
    properties: list[tuple[str, str | None]]  # (name, numpy type code); None for a list property


def _read_ply(data: bytes, suffix: str, what: str) -> np.ndarray:
    header_end = data.find(b"end_header")
    if not data.startswith(b"ply") or header_end < 0:
        raise CloudFileError(f"{what} is not a PLY file (no 'ply' ... 'end_header' header)")
    body_start = data.find(b"\n", header_end) + 1
    if body_start == 0:
        raise CloudFileError(f"{what} is truncated: it ends in its header")
    header = data[:header_end].decode("ascii", errors="replace").splitlines()
    byte_order, elements = _ply_header(header, what)
    vertex = next((e for e in elements if e.name == "vertex"), None)
    if vertex is None:
        raise CloudFileError(f"{what} has no 'element vertex' in its header")
    names = [p for p, _ in vertex.properties]
    if not {"x", "y", "z"} <= set(names):
        raise CloudFileError(f"{what}: its vertices have properties {names}, not x, y and z")
    before = elements[: elements.index(vertex)]
    body = data[body_start:]
    if byte_order is None:
        columns = _ply_ascii_vertices(body, vertex, sum(e.count for e in before), what)
    else:
        columns = _ply_binary_vertices(body, vertex, before, byte_order, what)
    return np.stack([columns[axis] for axis in ("x", "y", "z")], axis=1)


def _ply_header(lines: list[str], what: str) -> tuple[str | None, list[_PlyElement]]:
    byte_order: str | None = None
    found_format = False
    elements: list[_PlyElement] = []
    for line in lines[1:]:
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format" and len(words) >= 2 and words[1] in _PLY_FORMATS:
            byte_order, found_format = _PLY_FORMATS[words[1]], True
        elif words[0] == "element" and len(words) == 3:
            elements.append(_PlyElement(words[1], _count(words[2], 0, what), []))
        elif words[0] == "property" and elements and len(words) == 3 and words[1] in _PLY_TYPES:
            elements[-1].properties.append((words[2], _PLY_TYPES[words[1]]))
        elif words[0] == "property" and elements and len(words) == 5 and words[1] == "list":
            elements[-1].properties.append((words[4], None))
        else:
            raise CloudFileError(f"{what} has a header line the PLY format does not allow: {line!r}")
    if not found_format:
        raise CloudFileError(f"{what} has no 'format ascii|binary_little_endian|binary_big_endian' line")
    return byte_order, elements


def _ply_ascii_vertices(body: bytes, vertex: _PlyElement, skip: int, what: str) -> dict[str, np.ndarray]:
    lines = body.decode("ascii", errors="replace").split("\n")
    complete = lines[:-1] if lines[-1].strip() else lines  # a last line without its end may be cut
    available = max(0, min(len(complete), skip + vertex.count) - skip)
    if available < vertex.count:
        raise CloudFileError(
            f"{what} is truncated: its header says {vertex.count} vertices, it holds {available} complete ones"
        )
    rows = [line.split() for line in complete[skip : skip + vertex.count]]
    width = len(vertex.properties)
    if any(p is None for _, p in vertex.properties):
        raise CloudFileError(f"{what}: its vertices have list properties, which a point cloud does not use")
    for i, row in enumerate(rows):
        if len(row) != width:
            raise CloudFileError(f"{what}: vertex {i} has {len(row)} values, the header gives {width} properties")
    values = _numbers(rows, list(range(skip + 1, skip + 1 + len(rows))), what)
    return {name: values[:, i] for i, (name, _) in enumerate(vertex.properties)}


def _ply_binary_vertices(
    body: bytes, vertex: _PlyElement, before: list[_PlyElement], byte_order: str, what: str
) -> dict[str, np.ndarray]:
    offset = 0
    for element in (*before, vertex):
        if any(code is None for _, code in element.properties):
            raise CloudFileError(f"{what}: element {element.name!r} has list properties; cannot find the vertices")
    for element in before:
        offset += element.count * _ply_dtype(element, byte_order).itemsize
    dtype = _ply_dtype(vertex, byte_order)
    available = max(0, (len(body) - offset) // dtype.itemsize)
    if available < vertex.count:
        raise CloudFileError(
            f"{what} is truncated: its header says {vertex.count} vertices, it holds {available} complete ones"
        )
    records = np.frombuffer(body, dtype=dtype, count=vertex.count, offset=offset)
    return {name: records[name].astype(np.float64) for name in ("x", "y", "z")}


def _ply_dtype(element: _PlyElement, byte_order: str) -> np.dtype:
    return np.dtype([(name, byte_order + code) for name, code in element.properties])  # type: ignore[operator]


# --- .pcd -----------------------------------------------------------------------------


def _read_pcd(data: bytes, suffix: str, what: str) -> np.ndarray:
    header, body = _pcd_header(data, what)
    fields = header.get("FIELDS", [])
    if not {"x", "y", "z"} <= set(fields):
        raise CloudFileError(f"{what}: its fields are {fields}, not x, y and z")
    sizes = [_count(v, 0, what) for v in header.get("SIZE", [])]
    types = header.get("TYPE", [])
    counts = [_count(v, 0, what) for v in header.get("COUNT", ["1"] * len(fields))]
    if not len(fields) == len(sizes) == len(types) == len(counts):
        raise CloudFileError(f"{what}: FIELDS, SIZE, TYPE and COUNT have different lengths")
    width, height = (_count(header.get(key, ["0"])[0], 0, what) for key in ("WIDTH", "HEIGHT"))
    n = _count(header.get("POINTS", [str(width * height)])[0], 0, what)
    mode = header.get("DATA", [""])[0]
    if mode == "ascii":
        lines = _complete_lines(_decode(body, what), what)
        rows = [line.split() for line in lines if line.strip()]
        if len(rows) < n:
            raise CloudFileError(f"{what} is truncated: its header says {n} points, it holds {len(rows)} complete ones")
        for i, row in enumerate(rows[:n]):
            if len(row) != sum(counts):
                raise CloudFileError(f"{what}: point {i} has {len(row)} values, the header gives {sum(counts)}")
        values = _numbers(rows[:n], list(range(1, n + 1)), what)
        starts = np.cumsum([0, *counts])
        return values[:, [int(starts[fields.index(axis)]) for axis in ("x", "y", "z")]]
    dtype = np.dtype([(f, _pcd_code(t, s, what), (c,)) for f, s, t, c in zip(fields, sizes, types, counts)])
    if mode == "binary":
        available = len(body) // dtype.itemsize
        if available < n:
            raise CloudFileError(f"{what} is truncated: its header says {n} points, it holds {available} complete ones")
        records = np.frombuffer(body, dtype=dtype, count=n)
        return np.stack([records[axis][:, 0] for axis in ("x", "y", "z")], axis=1)
    if mode == "binary_compressed":
        raw = _pcd_decompress(body, n * dtype.itemsize, what)
        columns, offset = {}, 0
        for field, size, code, count in zip(fields, sizes, types, counts):
            nbytes = n * size * count
            columns[field] = np.frombuffer(raw, _pcd_code(code, size, what), n * count, offset).reshape(n, count)[:, 0]
            offset += nbytes
        return np.stack([columns[axis] for axis in ("x", "y", "z")], axis=1)
    raise CloudFileError(f"{what}: DATA {mode!r} is not ascii, binary or binary_compressed")


def _pcd_header(data: bytes, what: str) -> tuple[dict[str, list[str]], bytes]:
    header: dict[str, list[str]] = {}
    start = 0
    while "DATA" not in header:
        end = data.find(b"\n", start)
        if end < 0:
            raise CloudFileError(f"{what} is not a PCD file or is cut in its header (no DATA line)")
        words = data[start:end].decode("ascii", errors="replace").split()
        start = end + 1
        if words and not words[0].startswith("#"):
            header[words[0].upper()] = words[1:]
        if start > 16384:  # a real header is a dozen short lines
            raise CloudFileError(f"{what} is not a PCD file (no DATA line in its first 16 kB)")
    return header, data[start:]


def _pcd_code(kind: str, size: int, what: str) -> str:
    code = {"F": "f", "I": "i", "U": "u"}.get(kind)
    if code is None or size not in (1, 2, 4, 8) or (code == "f" and size < 4):
        raise CloudFileError(f"{what}: field type {kind}{size} is not a PCD number type")
    return f"<{code}{size}"


def _pcd_decompress(body: bytes, expected: int, what: str) -> bytes:
    if len(body) < 8:
        raise CloudFileError(f"{what} is truncated: its compressed data is missing")
    compressed_size, size = struct.unpack("<II", body[:8])
    if size != expected:
        raise CloudFileError(f"{what}: its compressed data is {size} bytes, its header needs {expected}")
    if len(body) - 8 < compressed_size:
        raise CloudFileError(f"{what} is truncated: {len(body) - 8} of {compressed_size} compressed bytes are there")
    out = _lzf_decompress(body[8 : 8 + compressed_size])
    if out is None or len(out) != size:
        raise CloudFileError(f"{what}: its compressed data is damaged")
    return bytes(out)


def _lzf_decompress(data: bytes) -> bytearray | None:
    """LZF (liblzf's format, as PCD's binary_compressed uses it); None if the stream is damaged."""
    out = bytearray()
    i = 0
    while i < len(data):
        control = data[i]
        i += 1
        if control < 32:  # a run of control + 1 literal bytes
            run = data[i : i + control + 1]
            if len(run) != control + 1:
                return None
            out += run
            i += control + 1
            continue
        length = control >> 5  # a back reference: copy length + 2 bytes from earlier output
        if length == 7:
            if i >= len(data):
                return None
            length += data[i]
            i += 1
        if i >= len(data):
            return None
        start = len(out) - ((control & 0x1F) << 8) - data[i] - 1
        i += 1
        if start < 0:
            return None
        if start + length + 2 <= len(out):
            out += out[start : start + length + 2]
        else:
            for k in range(length + 2):  # byte by byte: the source overlaps what is written
                out.append(out[start + k])
    return out


_READERS: dict[str, Callable[[bytes, str, str], np.ndarray]] = {
    ".npy": _read_npy,
    ".ply": _read_ply,
    ".pcd": _read_pcd,
    **dict.fromkeys(_TEXT_COLUMNS, _read_text),
}
