"""cumulo — model, light and render volumetric clouds.

The C++ core (OpenVDB, TBB) lives in ``cumulo._core``; this package is the
Python API the CLI is built on::

    import cumulo
    grids = cumulo.io.read_vdb("cloud.vdb")
    cloud = cumulo.model.build(cumulo.model.default_source(), cumulo.model.preset("thesis"))
    cumulo.io.write_vdb("cloud.vdb", cloud.grids())
"""
from ._core import Error, InputError, IoError, ParseError, Grid, set_threads, get_threads
from . import io, model, render, comp, tracks

__version__ = "0.1.0"

__all__ = ["Error", "IoError", "ParseError", "InputError", "Grid", "io", "model", "render", "comp", "tracks",
           "set_threads", "get_threads", "__version__"]
