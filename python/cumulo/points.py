"""Point sets exported from Houdini — PLY vertices or CSV rows — as groups
of interior lights (the thesis placed its interior lights this way).

PLY: the ``vertex`` element's ``x y z`` and, when present, colour
(``red green blue`` as uchar 0–255 or float 0–1, or Houdini's ``Cd``-style
``r g b``) and ``intensity``; ascii, binary little or big endian, read by
the C++ PLY reader the proxy meshes use (``_core.read_ply_vertices``: the
same checks and messages). Other elements (faces) are ignored. CSV: a
header row naming ``x,y,z`` and optionally ``r,g,b`` (0–1) and
``intensity``. USD: ``stage.usd:/World/lights``, a ``UsdGeomPoints`` prim
(cumulo.usd.read_points: world space, ``primvars:displayColor``,
``primvars:intensity``).
"""
from __future__ import annotations

import csv
import os
from typing import TYPE_CHECKING, Dict

# numpy is imported in the functions that use it (0.05 s a command that
# needs none does not pay).
if TYPE_CHECKING:
    import numpy as np
from . import _core
from ._core import IoError, ParseError

__all__ = ["read_points"]


def read_points(path: str) -> Dict[str, np.ndarray]:
    """Columns by name: 'P' (N, 3) always; 'Cd' (N, 3) and 'intensity' (N,)
    when the file has them."""
    import numpy as np
    path = os.fspath(path)
    from .usd import split_prim_path
    usd_prim = split_prim_path(path)
    if usd_prim is None and not os.path.isfile(path):
        raise IoError(f"{path}: no such file")
    ext = os.path.splitext(path)[1].lower()
    if usd_prim is not None:
        from . import usd
        cols = usd.read_points(*usd_prim)
    elif ext == ".ply":
        cols = _read_ply(path)
    elif ext == ".csv":
        cols = _read_csv(path)
    else:
        raise IoError(f"{path}: unknown points file type '{ext}' (use .ply, .csv or stage.usd:/prim/path)")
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
    if len(out["P"]) == 0:
        raise ParseError(f"{path}: no points")
    for k, v in out.items():
        if not np.all(np.isfinite(v)):
            bad = int(np.argwhere((~np.isfinite(v.reshape(len(v), -1))).any(axis=1))[0][0])
            raise ParseError(f"{path}: point {bad} has a non-finite {k}")
    return out


def _read_ply(path: str) -> Dict[str, np.ndarray]:
    """The vertex columns; 8-bit colour stays uint8 (read_points scales it)."""
    import numpy as np
    return {name: (values.astype(np.uint8) if kind == "uint8" else values)
            for name, (kind, values) in _core.read_ply_vertices(path).items()}


def _read_csv(path: str) -> Dict[str, np.ndarray]:
    import numpy as np
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            rows = list(csv.reader(f))
    except UnicodeDecodeError as e:
        raise ParseError(f"{path}: not UTF-8 text (byte {e.start})") from None
    except csv.Error as e:
        raise ParseError(f"{path}: not a CSV file ({e})") from None
    if not rows:
        raise ParseError(f"{path}: empty CSV")
    head = [h.strip().lower() for h in rows[0]]
    if not head or not all(head):
        raise ParseError(f"{path}:1: the header needs a name for every column, got {rows[0]!r:.80}")
    dup = sorted({h for h in head if head.count(h) > 1})
    if dup:
        raise ParseError(f"{path}:1: column {dup[0]!r} is named twice")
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
