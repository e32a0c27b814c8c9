"""Compositing on images: regrade light passes, deep flatten / merge /
held-out flatten, depth maps.

Every operation takes images in memory — cumulo's ``Image`` and
``DeepImage``, e.g. a render's ``result.image`` and ``result.deep`` — or
paths to files, and returns an image; given an output path, it also writes
it. The names are those of the C++ core (include/cumulo/comp/, on
OpenImageIO's ImageBufAlgo and DeepData)::

    from cumulo import comp, render
    r = render.render(scene, want_deep=True)
    both = comp.deep_merge([r.deep, "other.deep.exr"], "out/both.deep.exr")   # no need to write r.deep first
    flat = comp.deep_flatten(both, "out/both.exr")
    comp.regrade("cloud.exr", ["key=1,0.9,0.6@1.2", "fill=0.3,0.4,0.8"], plate="sky.png",
                 exr="out/comp.exr", png="out/comp.png")
    comp.depth("cloud.exr", "out/depth.exr", normalized=True)

Files are taken over their display window (an EXR's data window may be
smaller, e.g. deep_lowres_Trunks.exr); errors name the file. Deep inputs,
files or images, are made canonical first (``tidy``: R, G, B, A, Z, ZBack
first, a missing ZBack is Z, missing R, G, B are 0; samples sorted and not
overlapping); deep outputs are written with deepImageState = TIDY, flat
outputs as float EXRs. Every output is written atomically (a temporary name,
then renamed), after all the inputs were read and checked, so a failure
leaves nothing behind.
"""
from __future__ import annotations

import dataclasses
import os
import re
from typing import TYPE_CHECKING, Iterable, List, Mapping, Optional, Sequence, Tuple, Union

from . import _core
from ._core import Error, InputError

if TYPE_CHECKING:
    from . import _imageio  # noqa: F401  imported on first use (OIIO): see each function

__all__ = ["Grade", "parse_grade", "light_passes", "regrade", "deep_flatten", "deep_merge",
           "deep_flatten_held_out", "depth", "read_deep", "read_flat", "tidy", "is_tidy"]

PathLike = Union[str, os.PathLike]
FlatInput = Union[PathLike, "_core.Image"]
DeepInput = Union[PathLike, "_core.DeepImage"]


@dataclasses.dataclass
class Grade:
    """A light pass's new colour and intensity: pass RGB × color × intensity
    (the fields of the C++ ``cumulo::comp::Grade``)."""
    name: str
    color: Tuple[float, float, float] = (1.0, 1.0, 1.0)
    intensity: float = 1.0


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


# ---- the file edge ---------------------------------------------------------------------


def _is_path(x) -> bool:
    return isinstance(x, (str, os.PathLike))


def _source(x, kind: type, what: str):
    """A path as str, or an image of ``kind`` as it is."""
    if _is_path(x):
        return os.fspath(x)
    if isinstance(x, kind):
        return x
    raise TypeError(f"{what}: expected a path or a cumulo {kind.__name__}, got {type(x).__name__}")


def _check_out(path: Optional[PathLike], ext: str) -> Optional[str]:
    if path is None:
        return None
    from .render import check_output
    path = os.fspath(path)
    check_output(path, ext)
    return path


def _carried(source) -> list:
    """The header attributes an output made from ``source`` carries: a
    file's camera (worldToCamera, worldToNDC, cumulo/camera/*); an image in
    memory has none."""
    if not isinstance(source, str):
        return []
    return list(_core.carried_attributes(_core.read_exr_attributes(source)))


def _write_exr(path: str, image: "_core.Image", attributes=(), typed=()) -> None:
    o = _core.ExrOptions()
    o.half = False
    o.attributes = list(attributes)
    o.typed_attributes = list(typed)
    _core.write_exr(path, image, o)


def _deep_images(items: Sequence, names: Sequence[str], same_channels: bool):
    """Paths read (canonical), images kept; checked pairwise against the
    first, naming each by its file or by ``names``."""
    from . import _imageio
    labels = [os.fspath(x) if _is_path(x) else n for x, n in zip(items, names)]
    images = [_imageio.read_deep(os.fspath(x)) if _is_path(x) else x for x in items]
    for i in range(1, len(images)):
        _imageio.check_matching(images[0], labels[0], images[i], labels[i], same_channels)
    return images, labels


# ---- operations ------------------------------------------------------------------------


def light_passes(input: FlatInput) -> List[str]:
    """The light passes (``<name>.R/.G/.B``) of a flat image, in channel order."""
    from . import _imageio
    return list(_imageio.light_passes(_source(input, _core.Image, "light_passes")))


def regrade(input: FlatInput, grades: Union[None, Mapping, Iterable[GradeSpec]] = None,
            plate: Optional[FlatInput] = None, exr: Optional[PathLike] = None,
            png: Optional[PathLike] = None,
            background: Tuple[float, float, float] = (0.0, 0.0, 0.0), plate_colorspace: str = "",
            working_space: Optional[str] = None, display: str = "", view: str = "") -> "_core.Image":
    """Recolour and rescale the light passes of a flat image and sum them
    into a new beauty (premultiplied; alpha = the input's A); passes without
    a grade keep grade 1. ``grades``: Grade objects, ``"NAME=R,G,B[@I]"``
    strings, ``(name, (r, g, b)[, intensity])`` tuples, or a mapping
    ``{name: (r, g, b)}`` / ``{name: ((r, g, b), intensity)}``.

    An image without light passes is an RGB pack (thesis Fig. 3.5): its
    passes are "R", "G", "B", each a mono light. With ``plate`` (an image in
    the working space, or an OpenEXR, HDR, PNG, TIFF or JPEG file, its colours converted from
    ``plate_colorspace`` — by default the space the file names, else sRGB
    for 8/16-bit files; stretched to the render's size when it differs) the
    beauty goes over it. ``working_space``: the render's (by default the one
    its EXR names in ``cumulo/working_space``, else lin_rec709); grade
    colours are numbers in it. Returns the image (R, G, B, A, graded
    ``<pass>.R/G/B``, Z); writes it to ``exr`` (float, with the working
    space's chromaticities) and a PNG preview (over ``background``, through
    ``display``/``view``) when given."""
    from . import _imageio, color
    exr_path, png_path = _check_out(exr, "exr"), _check_out(png, "png")
    g = _grades(grades)
    src = _source(input, _core.Image, "regrade")
    carried = _carried(src)   # the input file's header, read once
    if working_space is None:
        working_space = next((a.value for a in carried if a.name == "cumulo/working_space"),
                             "") or color.DEFAULT_WORKING_SPACE
    space, _, _ = color.check(working_space, display, view, where="comp")
    if plate is not None and not (isinstance(plate, str) and not plate):
        plate = _source(plate, _core.Image, "regrade plate")
        if isinstance(plate, str):
            plate = color.read_image(plate, space, plate_colorspace)
    else:
        plate = None
    img = _imageio.regrade(src, g, plate)  # a path or an image; errors name the file
    if exr_path:
        _write_exr(exr_path, img, [("cumulo/working_space", space)],
                   typed=[a for a in carried if a.name not in ("chromaticities", "cumulo/working_space")]
                   + [_core.ExrAttribute("chromaticities", color.chromaticities(space))])
    if png_path:
        color.write_png(png_path, img, background, space, display, view)
    return img


def deep_flatten(input: DeepInput, output: Optional[PathLike] = None,
                 png: Optional[PathLike] = None) -> "_core.Image":
    """Flatten a deep image (OIIO's ImageBufAlgo::flatten, front-to-back
    "over"): R, G, B, A, Z and any other channels (ZBack dropped); Z is 0
    where A = 0, as in a flat render. Returns the flat image; writes it as a
    float EXR to ``output`` (with the input file's camera attributes) and a
    PNG preview to ``png`` when given."""
    from . import _imageio
    out, png_path = _check_out(output, "exr"), _check_out(png, "png")
    src = _source(input, _core.DeepImage, "deep_flatten")
    img = _imageio.deep_flatten(src)
    if out:
        _write_exr(out, img, typed=_carried(src))
    if png_path:
        from . import color
        color.write_png(png_path, img)
    return img


def deep_merge(inputs: Sequence[DeepInput], output: Optional[PathLike] = None,
               occlusion_cull: bool = False) -> "_core.DeepImage":
    """Merge deep images (one size, one set of channels; OIIO's
    ImageBufAlgo::deep_merge, pairwise in order) into one canonical, tidy
    deep image, returned and, given ``output``, written as a deep EXR. With
    ``occlusion_cull``, samples behind a sample of alpha ≥ 1 are dropped."""
    from . import _imageio
    out = _check_out(output, "exr")
    items = [_source(x, _core.DeepImage, "deep_merge") for x in inputs]
    if all(isinstance(x, str) for x in items):
        merged = _imageio.deep_merge(items, bool(occlusion_cull))
        labels = items
    else:
        images, labels = _deep_images(items, [f"input {i + 1}" for i in range(len(items))], True)
        merged = _imageio.deep_merge(images, bool(occlusion_cull))
    if out:
        if not _imageio.is_tidy(merged):
            raise Error(f"{out}: internal error: deep samples are not tidy")
        o = _core.DeepExrOptions()
        o.attributes = [("cumulo/comp", " ".join(["deep_merge"] + (["--occlusion-cull"] if occlusion_cull else [])
                                                 + labels))]
        # The first input's camera, as Nuke's DeepMerge passes one input's metadata.
        o.typed_attributes = _carried(items[0])
        _core.write_deep_exr(out, merged, o)
    return merged


def deep_flatten_held_out(source: DeepInput, holdout: DeepInput,
                          output: Optional[PathLike] = None) -> "_core.Image":
    """The flat image of ``source`` seen through ``holdout``, like Nuke's
    DeepHoldout: source's samples composited front to back, each weighted by
    the holdout's transmittance at its depth. Any holdout sample holds out,
    volumetrically (a cloud chunk holds out the one behind it), not only
    opaque ones as in OIIO's deep_holdout, which returns a deep image.
    Channels: source's without Z and ZBack, then Z. Returns it; writes a flat
    float EXR to ``output`` (with the source file's camera attributes) when
    given."""
    from . import _imageio
    out = _check_out(output, "exr")
    s = _source(source, _core.DeepImage, "deep_flatten_held_out")
    h = _source(holdout, _core.DeepImage, "deep_flatten_held_out holdout")
    camera = _carried(s)
    if isinstance(s, str) and isinstance(h, str):
        img = _imageio.deep_flatten_held_out(s, h)
    else:
        (s, h), _ = _deep_images([s, h], ["the source", "the holdout"], False)
        img = _imageio.deep_flatten_held_out(s, h)
    if out:
        _write_exr(out, img, typed=camera)
    return img


def depth(input: Union[FlatInput, "_core.DeepImage"], output: Optional[PathLike] = None,
          normalized: bool = False) -> "_core.Image":
    """A depth map for defocus from a flat image's Z or a deep image
    (flattened by OIIO). Channels Z, A (Z = 0 where A = 0); with
    ``normalized``, Y, A where Y is the thesis's reversed normalized depth
    ``(z_max − z) / (z_max − z_min)`` over the covered pixels (1 nearest,
    0 farthest and where A = 0). The EXR written to ``output`` records z_min,
    z_max in its ``cumulo/depth_range`` attribute."""
    from . import _imageio
    out = _check_out(output, "exr")
    src = input if isinstance(input, _core.DeepImage) else _source(input, _core.Image, "depth")
    camera = _carried(src)
    if isinstance(src, _core.DeepImage):
        src = _imageio.deep_flatten(src)
    img = _imageio.depth(src, bool(normalized))
    if out:
        lo, hi = _imageio.depth_range(src)
        _write_exr(out, img, [("cumulo/depth_range", f"{lo:.9g} {hi:.9g}"),
                              ("cumulo/depth", "normalized reversed (1 at z_min, 0 at z_max)" if normalized
                               else "camera depth, 0 where A = 0")], camera)
    return img


def read_deep(path: PathLike) -> "_core.DeepImage":
    """A deep file as a canonical DeepImage (display window, R, G, B, A, Z,
    ZBack first, tidy, float)."""
    from . import _imageio
    return _imageio.read_deep(os.fspath(path))


def read_flat(path: PathLike) -> "_core.Image":
    """A flat file over its display window, float, as stored (no colour conversion; a deep
    file is refused: flatten it with ``deep_flatten``)."""
    from . import _imageio
    return _imageio.read_flat(os.fspath(path))


def tidy(image: "_core.DeepImage") -> "_core.DeepImage":
    """``image`` canonical, as every deep operation takes its inputs: R, G,
    B, A, Z, ZBack first, samples sorted front to back and not overlapping."""
    from . import _imageio
    return _imageio.tidy(image)


def is_tidy(image: "_core.DeepImage") -> bool:
    """Whether ``image`` is canonical (see ``tidy``)."""
    from . import _imageio
    return bool(_imageio.is_tidy(image))
