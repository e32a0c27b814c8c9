"""Point sets exported from Houdini — PLY vertices or CSV rows — as groups
of interior lights (the thesis placed its interior lights this way).

PLY: the ``vertex`` element's ``x y z`` and, when present, colour
(``red green blue`` as uchar 0–255 or float 0–1, or Houdini's ``Cd``-style
``r g b``) and ``intensity``; ascii, binary little or big endian. Other
elements (faces) are ignored. CSV: a header row naming ``x,y,z`` and
optionally ``r,g,b`` (0–1) and ``intensity``.
"""
from __future__ import annotations

import csv
import os
from typing import TYPE_CHECKING, Dict, List

# numpy is imported in the functions that use it (0.05 s a command that
# needs none does not pay).
if TYPE_CHECKING:
    import numpy as np
from ._core import IoError, ParseError

__all__ = ["read_points"]

_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


def read_points(path: str) -> Dict[str, np.ndarray]:
    """Columns by name: 'P' (N, 3) always; 'Cd' (N, 3) and 'intensity' (N,)
    when the file has them."""
    import numpy as np
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise IoError(f"{path}: no such file")
    ext = os.path.splitext(path)[1].lower()
    if ext == ".ply":
        cols = _read_ply(path)
    elif ext == ".csv":
        cols = _read_csv(path)
    else:
        raise IoError(f"{path}: unknown points file type '{ext}' (use .ply or .csv)")
    if "x" not in cols or "y" not in cols or "z" not in cols:
        raise ParseError(f"{path}: points need x, y and z")
    out = {"P": np.stack([cols["x"], cols["y"], cols["z"]], axis=1).astype(np.float64)}
    for trio in (("red", "green", "blue"), ("r", "g", "b")):
        if all(t in cols for t in trio):
            c = np.stack([cols[t] for t in trio], axis=1).astype(np.float64)
            if cols[trio[0]].dtype == np.uint8:
                c = c / 255.0
            out["Cd"] = c
            break
    if "intensity" in cols:
        out["intensity"] = cols["intensity"].astype(np.float64)
    for k, v in out.items():
        if not np.all(np.isfinite(v)):
            bad = int(np.argwhere(~np.isfinite(v.reshape(len(v), -1)).any(axis=1))[0][0])
            raise ParseError(f"{path}: point {bad} has a non-finite {k}")
    if len(out["P"]) == 0:
        raise ParseError(f"{path}: no points")
    return out


def _read_ply(path: str) -> Dict[str, np.ndarray]:
    import numpy as np
    with open(path, "rb") as f:
        data = f.read()
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise ParseError(f"{path}: not a PLY file (no 'ply' magic or no end_header)")
    header = data[:end].decode("ascii", "replace").splitlines()
    body_start = data.index(b"\n", end) + 1
    fmt = None
    elements: List[list] = []  # [name, count, [(prop, type or ('list', ct, it))]]
    for lineno, line in enumerate(header, 1):
        w = line.split()
        if not w or w[0] in ("ply", "comment", "obj_info"):
            continue
        if w[0] == "format":
            fmt = w[1]
        elif w[0] == "element":
            elements.append([w[1], int(w[2]), []])
        elif w[0] == "property":
            if not elements:
                raise ParseError(f"{path}:{lineno}: property before any element")
            if w[1] == "list":
                elements[-1][2].append((w[4], ("list", w[2], w[3])))
            else:
                if w[1] not in _PLY_TYPES:
                    raise ParseError(f"{path}:{lineno}: unknown PLY type '{w[1]}'")
                elements[-1][2].append((w[2], w[1]))
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise ParseError(f"{path}: unsupported PLY format '{fmt}'")
    if not elements or elements[0][0] != "vertex":
        raise ParseError(f"{path}: the first PLY element must be 'vertex'")
    name, count, props = elements[0]
    if any(isinstance(t, tuple) for _, t in props):
        raise ParseError(f"{path}: list properties on vertices are not supported")
    if fmt == "ascii":
        lines = data[body_start:].decode("ascii", "replace").splitlines()
        if len(lines) < count:
            raise ParseError(f"{path}: {count} vertices announced, {len(lines)} lines found")
        try:
            arr = np.array([[float(v) for v in lines[i].split()[:len(props)]] for i in range(count)])
        except ValueError as e:
            raise ParseError(f"{path}: bad vertex line ({e})") from None
        if arr.shape != (count, len(props)):
            raise ParseError(f"{path}: a vertex line has too few values")
        return {p: (arr[:, i].astype(np.uint8) if t in ("uchar", "uint8") else arr[:, i])
                for i, (p, t) in enumerate(props)}
    endian = "<" if fmt == "binary_little_endian" else ">"
    dt = np.dtype([(p, endian + _PLY_TYPES[t]) for p, t in props])
    need = dt.itemsize * count
    if len(data) - body_start < need:
        raise ParseError(f"{path}: truncated PLY ({len(data) - body_start} bytes of vertex data, {need} needed)")
    rec = np.frombuffer(data, dtype=dt, count=count, offset=body_start)
    return {p: rec[p].astype(rec[p].dtype.newbyteorder("=")) for p, _ in props}


def _read_csv(path: str) -> Dict[str, np.ndarray]:
    import numpy as np
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ParseError(f"{path}: empty CSV")
    head = [h.strip().lower() for h in rows[0]]
    vals = []
    for i, r in enumerate(rows[1:], 2):
        if not r or all(not c.strip() for c in r):
            continue
        if len(r) != len(head):
            raise ParseError(f"{path}:{i}: {len(r)} values, the header has {len(head)}")
        try:
            vals.append([float(c) for c in r])
        except ValueError:
            raise ParseError(f"{path}:{i}: a value is not a number") from None
    arr = np.array(vals, dtype=np.float64).reshape(-1, len(head))
    return {h: arr[:, i] for i, h in enumerate(head)}
