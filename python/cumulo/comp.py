"""Compositing: regrade light passes, deep flatten / merge / holdout, depth.

Thin wrappers over the C++ core (OpenImageIO's ImageBufAlgo and DeepData;
see include/cumulo/io/compositing.h)::

    from cumulo import comp
    comp.comp("cloud.exr", ["key=1,0.9,0.6@1.2", "fill=0.3,0.4,0.8"], plate="sky.png",
              exr="out/comp.exr", png="out/comp.png")
    comp.deep_merge(["left.deep.exr", "right.deep.exr"], "out/both.deep.exr")
    comp.deep_flatten("out/both.deep.exr", "out/both.exr")
    comp.depth("cloud.exr", "out/depth.exr", normalized=True)

Images are taken over their display window (an EXR's data window may be
smaller, e.g. deep_lowres_Trunks.exr). Deep inputs are read as R, G, B, A,
Z, ZBack first (a missing ZBack is Z, missing R, G, B are 0), their samples
made tidy; deep outputs are written with deepImageState = TIDY. Flat
outputs are float EXRs. Every output is written atomically, after all the
inputs were read and checked, so a failure leaves nothing behind.
"""
from __future__ import annotations

import dataclasses
import os
import re
from typing import TYPE_CHECKING, Iterable, List, Mapping, Optional, Sequence, Tuple, Union

from . import _core
from ._core import InputError

if TYPE_CHECKING:
    from . import _imageio  # imported on first use (OIIO): see each function

__all__ = ["Grade", "parse_grade", "comp", "light_passes", "deep_flatten", "deep_merge", "deep_holdout",
           "depth", "read_deep"]

PathLike = Union[str, os.PathLike]


@dataclasses.dataclass
class Grade:
    """A light pass's new colour and intensity: pass RGB × color × intensity."""
    name: str
    color: Tuple[float, float, float] = (1.0, 1.0, 1.0)
    intensity: float = 1.0

    def to_core(self) -> "_imageio.PassGrade":
        from . import _imageio
        return _imageio.PassGrade(self.name, tuple(float(c) for c in self.color), float(self.intensity))


_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_GRADE = re.compile(rf"^(?P<name>[^=]+)=(?:(?P<rgb>{_NUM},{_NUM},{_NUM}))?(?:@(?P<i>{_NUM}))?$")


def parse_grade(text: str) -> Grade:
    """``NAME=R,G,B[@INTENSITY]`` or ``NAME=@INTENSITY`` (colour kept):
    ``key=1,0.9,0.6@1.2``, ``fill=0.3,0.4,0.8``, ``rim=@0.5``."""
    m = _GRADE.match(text.replace(" ", ""))
    if not m or (m.group("rgb") is None and m.group("i") is None):
        raise InputError(f"--pass {text}: expected NAME=R,G,B[@INTENSITY] or NAME=@INTENSITY "
                         "(e.g. key=1,0.9,0.6@1.2)")
    color = tuple(float(v) for v in m.group("rgb").split(",")) if m.group("rgb") else (1.0, 1.0, 1.0)
    return Grade(m.group("name"), color, float(m.group("i")) if m.group("i") else 1.0)


GradeSpec = Union[Grade, str, Tuple[str, Sequence[float]], Tuple[str, Sequence[float], float]]


def _grades(grades: Union[None, Mapping, Iterable[GradeSpec]]) -> List[Grade]:
    if grades is None:
        return []
    if isinstance(grades, Mapping):
        out = []
        for name, v in grades.items():
            if isinstance(v, Grade):
                out.append(dataclasses.replace(v, name=name))
            elif len(v) == 2 and not isinstance(v[0], (int, float)):
                out.append(Grade(name, tuple(v[0]), float(v[1])))   # {name: ((r, g, b), intensity)}
            else:
                out.append(Grade(name, tuple(v)))                   # {name: (r, g, b)}
        return out
    out = []
    for g in grades:
        if isinstance(g, Grade):
            out.append(g)
        elif isinstance(g, str):
            out.append(parse_grade(g))
        else:
            out.append(Grade(g[0], tuple(g[1]), float(g[2]) if len(g) > 2 else 1.0))
    return out


def _check_out(path: Optional[PathLike], ext: str) -> Optional[str]:
    if path is None:
        return None
    from .render import check_output
    path = os.fspath(path)
    check_output(path, ext)
    return path


def _write_exr(path: str, image: "_core.Image") -> None:
    o = _core.ExrOptions()
    o.half = False
    _core.write_exr(path, image, o)


def light_passes(input: PathLike) -> List[str]:
    """The light passes (``<name>.R/.G/.B``) of a flat EXR, in channel order."""
    from . import _imageio
    return list(_imageio.light_passes(os.fspath(input)))


def comp(input: PathLike, grades: Union[None, Mapping, Iterable[GradeSpec]] = None,
         plate: Optional[PathLike] = None, exr: Optional[PathLike] = None,
         png: Optional[PathLike] = None,
         background: Tuple[float, float, float] = (0.0, 0.0, 0.0)) -> "_core.Image":
    """Recolour and rescale the light passes of a flat EXR and sum them into
    a new beauty (premultiplied; alpha = the input's A); passes without a
    grade keep grade 1. ``grades``: Grade objects, ``"NAME=R,G,B[@I]"``
    strings, ``(name, (r, g, b)[, intensity])`` tuples, or a mapping
    ``{name: (r, g, b)}`` / ``{name: ((r, g, b), intensity)}``.

    An image without light passes is an RGB pack (thesis Fig. 3.5): its
    passes are "R", "G", "B", each a mono light. With ``plate`` (any image
    OIIO reads, stretched to the render's size when it differs) the beauty
    goes over it. Returns the image (R, G, B, A, graded ``<pass>.R/G/B``, Z);
    writes it to ``exr`` (float) and a PNG preview (over ``background``) when
    given."""
    from . import _imageio
    exr_path, png_path = _check_out(exr, "exr"), _check_out(png, "png")
    core = [g.to_core() for g in _grades(grades)]
    img = _imageio.comp(os.fspath(input), core, os.fspath(plate) if plate else "")
    if exr_path:
        _write_exr(exr_path, img)
    if png_path:
        _imageio.write_png(png_path, img, tuple(float(c) for c in background))
    return img


def deep_flatten(input: PathLike, output: Optional[PathLike] = None,
                 png: Optional[PathLike] = None) -> "_core.Image":
    """Flatten a deep EXR (OIIO's ImageBufAlgo::flatten) to a float EXR:
    R, G, B, A, Z and any other channels (ZBack dropped); Z is 1e30 where a
    pixel has no samples. Returns the flat image."""
    from . import _imageio
    out, png_path = _check_out(output, "exr"), _check_out(png, "png")
    img = _imageio.deep_flatten_image(os.fspath(input))
    if out:
        _write_exr(out, img)
    if png_path:
        _imageio.write_png(png_path, img, (0.0, 0.0, 0.0))
    return img


def deep_merge(inputs: Sequence[PathLike], output: PathLike, occlusion_cull: bool = False) -> str:
    """Merge deep EXRs (same display window and channels) into one tidy deep
    EXR (OIIO's ImageBufAlgo::deep_merge, pairwise in order)."""
    from . import _imageio
    out = _check_out(output, "exr")
    _imageio.deep_merge([os.fspath(p) for p in inputs], out, bool(occlusion_cull))
    return out


def deep_holdout(source: PathLike, holdout: PathLike, output: PathLike) -> str:
    """The flat image of ``source`` held out by ``holdout`` (Nuke's
    DeepHoldout): source's samples composited front to back, each weighted by
    the holdout's transmittance at its depth, so a cloud chunk can hold out
    another. Written as a flat float EXR."""
    from . import _imageio
    out = _check_out(output, "exr")
    _imageio.deep_holdout(os.fspath(source), os.fspath(holdout), out)
    return out


def depth(input: PathLike, output: Optional[PathLike] = None, normalized: bool = False) -> "_core.Image":
    """A depth map for defocus from a flat EXR's Z or a deep EXR (flattened
    by OIIO). Channels Z, A (Z = 0 where A = 0); with ``normalized``, Y, A
    where Y is the thesis's reversed normalized depth
    ``(z_max − z) / (z_max − z_min)`` over the covered pixels (1 nearest,
    0 farthest and where A = 0). The EXR records z_min, z_max in the
    ``cumulo/depth_range`` attribute."""
    from . import _imageio
    out = _check_out(output, "exr")
    src = os.fspath(input)
    img = _imageio.depth(src, bool(normalized))
    if out:
        lo, hi = _imageio.depth_range(src)
        o = _core.ExrOptions()
        o.half = False
        o.attributes = [("cumulo/depth_range", f"{lo:.9g} {hi:.9g}"),
                        ("cumulo/depth", "normalized reversed (1 at z_min, 0 at z_max)" if normalized
                         else "camera depth, 0 where A = 0")]
        _core.write_exr(out, img, o)
    return img


def read_deep(path: PathLike) -> "_core.DeepImage":
    """A deep EXR as cumulo's DeepImage (display window, R, G, B, A, Z,
    ZBack first, tidy, float)."""
    from . import _imageio
    return _imageio.read_deep_exr(os.fspath(path))
