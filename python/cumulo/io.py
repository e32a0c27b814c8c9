"""Reading and writing .vdb files; float grids to and from numpy.

Grids are :class:`cumulo.Grid` handles on OpenVDB grids. Dense arrays are
``float32`` of shape ``(nx, ny, nz)`` in C order, indexed ``[i, j, k]`` by the
grid's index coordinates minus ``origin``; ``index_to_world`` is a 4×4 matrix
for column vectors (``world = M @ [i, j, k, 1]``).
"""
from __future__ import annotations

import dataclasses
import os
from typing import TYPE_CHECKING, Dict, Iterable, Mapping, Optional, Sequence, Tuple, Union

# numpy is imported in the functions that use it (0.05 s a command that
# needs none does not pay).
if TYPE_CHECKING:
    import numpy as np
from . import _core
from ._core import Grid, InputError, IoError

PathLike = Union[str, os.PathLike]

__all__ = ["read_vdb", "write_vdb", "info", "DenseField", "grid_to_dense", "dense_to_grid"]


def read_vdb(path: PathLike) -> Dict[str, Grid]:
    """Every grid of a .vdb file, by name (fully loaded).

    Raises :class:`cumulo.IoError` for a missing, truncated or non-VDB file.
    """
    grids = _core.read_vdb(os.fspath(path))
    out: Dict[str, Grid] = {}
    for g in grids:
        name = g.name or f"grid{len(out)}"
        while name in out:  # VDB allows duplicate names; keep every grid
            name += "_"
        out[name] = g
    return out


def write_vdb(path: PathLike, grids: Union[Mapping[str, Grid], Iterable[Grid]]) -> None:
    """Write grids to ``path`` atomically (temporary name, then rename).

    A mapping's keys become the grid names.
    """
    if isinstance(grids, Mapping):
        items = []
        for name, g in grids.items():
            g.name = name
            items.append(g)
    else:
        items = list(grids)
    if not items:
        raise InputError(f"{os.fspath(path)}: no grids to write")
    _core.write_vdb(os.fspath(path), items)


def info(path: PathLike, grid: Optional[str] = None) -> list:
    """What ``cumulo info`` prints: one dict per grid (or only ``grid``).

    Raises :class:`cumulo.IoError` naming the file's grids when none is
    called ``grid``."""
    grids = _core.read_vdb(os.fspath(path))
    if grid is not None:
        found = [g for g in grids if g.name == grid]
        if not found:
            names = ", ".join(f"'{g.name}'" for g in grids)
            raise IoError(f"{os.fspath(path)}: no grid named '{grid}' (grids: {names})")
        grids = found
    return [g.info() for g in grids]


@dataclasses.dataclass
class DenseField:
    """A float grid as a dense array with its placement and metadata."""

    array: np.ndarray                 # float32, (nx, ny, nz)
    origin: Tuple[int, int, int]      # index coordinates of array[0, 0, 0]
    index_to_world: np.ndarray        # 4x4, column vectors
    background: float = 0.0
    name: str = "density"
    grid_class: str = "fog volume"
    metadata: dict = dataclasses.field(default_factory=dict)

    def world_points(self) -> np.ndarray:
        """World position of every voxel centre, shape (nx, ny, nz, 3)."""
        import numpy as np
        idx = np.indices(self.array.shape, dtype=np.float64)
        idx = idx + np.asarray(self.origin, dtype=np.float64).reshape(3, 1, 1, 1)
        m = self.index_to_world
        pts = np.tensordot(m[:3, :3], idx, axes=1) + m[:3, 3].reshape(3, 1, 1, 1)
        return np.moveaxis(pts, 0, -1)


def grid_to_dense(grid: Grid, bbox: Optional[Tuple[Sequence[int], Sequence[int]]] = None) -> DenseField:
    """Copy a float grid into a dense array over ``bbox`` (inclusive index
    bounds; default: the active voxels' bounds). One copy, straight from the
    tree into the numpy buffer."""
    import numpy as np
    if bbox is None:
        bbox = grid.active_bbox
        if bbox is None:
            raise InputError(f"grid '{grid.name}' has no active voxels")
    lo, hi = (tuple(int(v) for v in b) for b in bbox)
    shape = tuple(h - l + 1 for l, h in zip(lo, hi))
    if min(shape) <= 0:
        raise InputError(f"empty bbox {bbox}")
    arr = np.empty(shape, dtype=np.float32)
    grid._copy_to_array(arr, lo)
    return DenseField(array=arr, origin=lo, index_to_world=np.asarray(grid.index_to_world),
                      background=grid.background, name=grid.name,
                      grid_class=grid.grid_class, metadata=grid.metadata())


def dense_to_grid(field: Union[DenseField, np.ndarray], *, origin=(0, 0, 0), index_to_world=None,
                  voxel_size: float = 1.0, background: float = 0.0, tolerance: float = 0.0,
                  name: str = "density", grid_class: str = "fog volume",
                  metadata: Optional[Mapping] = None) -> Grid:
    """A float grid from a dense array: values within ``tolerance`` of the
    background stay inactive. A float32 C-contiguous array is read in place."""
    import numpy as np
    if isinstance(field, DenseField):
        arr, origin, index_to_world = field.array, field.origin, field.index_to_world
        background, name, grid_class = field.background, field.name, field.grid_class
        metadata = {**field.metadata, **(metadata or {})}
    else:
        arr = field
    arr = np.ascontiguousarray(arr, dtype=np.float32)
    if not np.all(np.isfinite(arr)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise InputError(f"dense array has a NaN or infinite value at {bad}")
    if arr.ndim != 3:
        raise InputError(f"dense array must be 3-D, got shape {arr.shape}")
    if index_to_world is None:
        if not voxel_size > 0:
            raise InputError(f"voxel_size must be > 0, got {voxel_size}")
        index_to_world = np.diag([voxel_size, voxel_size, voxel_size, 1.0])
    m = np.asarray(index_to_world, dtype=np.float64)
    if m.shape != (4, 4):
        raise InputError(f"index_to_world must be 4x4, got {m.shape}")
    g = _core._grid_from_array(arr, tuple(int(v) for v in origin), m.tolist(), float(background),
                               float(tolerance), name, grid_class)
    for k, v in (metadata or {}).items():
        g.set_metadata(k, v)
    return g
