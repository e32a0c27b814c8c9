"""Colour management with OpenColorIO (docs/color.md).

A render works in one scene-linear **working space** (``Settings.working_space``,
default ``lin_rec709``: linear Rec.709/sRGB primaries; ``ACEScg`` for an ACES
pipeline): the light colours, the medium's colour and the background are
numbers in that space, the EXR declares it (the standard ``chromaticities``
attribute, and ``cumulo/working_space``), plates and gobos are converted into
it from their own space, and PNG previews leave it through an OCIO display
and view.

The config is the file ``$OCIO`` names, else cumulo's own
(``cumulo/ocio/config.ocio``: the Academy/OCIO CG config's names, built from
OCIO's built-in transforms). OpenColorIO itself comes with OpenImageIO
(``cumulo._imageio``), so this module loads OIIO on first use.
"""
from __future__ import annotations

import os
from typing import Optional, Sequence, Tuple

from ._core import InputError, IoError

__all__ = ["SHIPPED_CONFIG", "DEFAULT_WORKING_SPACE", "config_path", "config", "check", "chromaticities",
           "convert", "read_image", "read_gobo", "write_png", "describe"]

#: cumulo's own OpenColorIO config, used when $OCIO is not set.
SHIPPED_CONFIG = os.path.join(os.path.dirname(os.path.abspath(__file__)), "ocio", "config.ocio")
#: Linear Rec.709 / sRGB primaries, D65 white: what cumulo rendered in before
#: colour management, and what an EXR without chromaticities means.
DEFAULT_WORKING_SPACE = "lin_rec709"

_configs: dict = {}

# The shipped config's answers for its default working space, given without
# reading the config (reading it loads OIIO, 0.2 s a process): an EXR-only
# render in the default space stays OIIO-free. tests/python/test_color.py
# checks they are what the config says.
_DEFAULT_NAMES = ("lin_rec709", "linear rec.709 (srgb)", "lin_rec709_srgb", "lin_srgb", "linear",
                  "utility - linear - srgb", "scene_linear", "default")
_DEFAULT_ANSWER = ("Linear Rec.709 (sRGB)", "sRGB", "Standard", (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290))


def _shipped_default(working_space: str, display: str = "", view: str = ""):
    if os.environ.get("OCIO") or display or view or working_space.lower() not in _DEFAULT_NAMES:
        return None
    return _DEFAULT_ANSWER


def config_path() -> str:
    """The config file in use: ``$OCIO`` when set, else :data:`SHIPPED_CONFIG`."""
    return os.environ.get("OCIO") or SHIPPED_CONFIG


def config(path: Optional[str] = None):
    """The OpenColorIO config (``cumulo._imageio.ColorConfig``) of ``path``
    (default :func:`config_path`), read once per file and process."""
    from . import _imageio
    p = os.fspath(path) if path else config_path()
    cfg = _configs.get(p)
    if cfg is None:
        try:
            cfg = _imageio.ColorConfig(p)
        except IoError as e:
            where = "$OCIO" if not path and os.environ.get("OCIO") else "OpenColorIO config"
            raise IoError(f"{where}: {e}") from None
        _configs[p] = cfg
    return cfg


def check(working_space: str = DEFAULT_WORKING_SPACE, display: str = "", view: str = "",
          where: str = "settings") -> Tuple[str, str, str]:
    """The canonical names of a working space and a preview display/view
    (empty = the config's defaults), or one InputError naming ``where`` and
    the field."""
    fast = _shipped_default(working_space, display, view)
    if fast:
        return fast[:3]
    cfg = config()
    try:
        ws = cfg.working_space(working_space, "working_space")
        d, v = cfg.display_view(display, view, "display/view")
    except InputError as e:
        raise InputError(f"{where}: {e}") from None
    return ws, d, v


def chromaticities(working_space: str = DEFAULT_WORKING_SPACE) -> list:
    """The 8 values of the EXR ``chromaticities`` attribute of a space (red,
    green, blue, white CIE xy)."""
    fast = _shipped_default(working_space)
    if fast:
        return list(fast[3])
    return list(config().chromaticities(working_space))


def convert(image, src: str, dst: str):
    """Every colour triple of a ``cumulo._core.Image`` (R,G,B and each light
    pass) from ``src`` to ``dst``, in place; returns the image."""
    config().convert(image, src, dst)
    return image


def read_image(path, working_space: str = DEFAULT_WORKING_SPACE, colorspace: str = ""):
    """An image file (OpenEXR, Radiance HDR, PNG, TIFF or JPEG) as float, its colours converted to
    ``working_space`` from ``colorspace`` (empty: the space the file names,
    else sRGB for 8/16-bit files and the working space for float files)."""
    from . import _imageio
    return _imageio.read_image(os.fspath(path), config(), working_space, colorspace)


def read_gobo(path, use_alpha: bool, working_space: str = DEFAULT_WORKING_SPACE, colorspace: str = ""):
    """A gobo (``cumulo._core.Gobo``): the file's alpha, or the luminance of
    its colours in the working space."""
    from . import _imageio
    return _imageio.read_gobo(os.fspath(path), bool(use_alpha), config(), working_space, colorspace)


def write_png(path, image, background: Sequence[float] = (0.0, 0.0, 0.0),
              working_space: str = DEFAULT_WORKING_SPACE, display: str = "", view: str = "") -> None:
    """An 8-bit PNG preview of a ``cumulo._core.Image`` (premultiplied, in
    ``working_space``) over ``background``, through the config's ``display``
    and ``view`` (empty: its defaults; cumulo's config: sRGB, Standard)."""
    from . import _imageio
    _imageio.write_png(os.fspath(path), image, tuple(float(c) for c in background), config(), working_space,
                       display, view)

def describe() -> str:
    """The config in use, its colour spaces (with aliases), displays and views."""
    cfg = config()
    lines = [f"OpenColorIO config: {config_path()}" + ("  ($OCIO)" if os.environ.get("OCIO") else ""),
             "colour spaces:"]
    for s in cfg.spaces():
        al = cfg.aliases(s)
        lines.append(f"  {s}" + (f"  (aliases: {', '.join(al)})" if al else ""))
    lines.append("displays and views (default first):")
    dd = cfg.default_display()
    for d in [dd] + [x for x in cfg.displays() if x != dd]:
        dv = cfg.default_view(d)
        views = [dv] + [v for v in cfg.views(d) if v != dv]
        lines.append(f"  {d}: " + ", ".join(views))
    return "\n".join(lines)
