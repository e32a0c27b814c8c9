"""Frame numbers and frame tokens: the one grammar for shots, outputs and gobos.

A frame range is ``"1-48"``, ``"1-48x2"`` (every 2nd), ``"7"`` or a comma
list of those; a frame token in a file name is a run of ``#`` (its length
is the zero padding: ``####`` → ``0007``) or printf's ``%04d`` / ``%d``.
Output patterns (:mod:`cumulo.shot`) and gobo sequences
(:mod:`cumulo.render`) use the same tokens.
"""
from __future__ import annotations

import os
import re
from typing import Iterable, List, Optional, Sequence, Union

from ._core import InputError

__all__ = ["MAX_FRAME", "parse_frames", "format_frames", "has_frame_token", "frame_file", "check_pattern"]

PathLike = Union[str, os.PathLike]
FrameSpec = Union[str, int, Iterable[int], None]

MAX_FRAME = 10 ** 6                  # the bound of <settings frame>

# ---- frame ranges ----------------------------------------------------------------

_ITEM = re.compile(r"(-?\d+)(?:-(-?\d+)(?:x(\d+))?)?\Z")


def parse_frames(spec: FrameSpec) -> List[int]:
    """``"1-48"``, ``"1-48x2"`` (every 2nd), ``"7"``, ``"1-10,20,30-40x5"`` →
    the sorted list of unique frames. Integers and lists of integers are
    accepted too. Bad syntax raises :class:`cumulo.InputError`
    ``bad frame range '<text>': <why>``."""
    if spec is None:
        raise InputError("bad frame range: none given")
    if isinstance(spec, bool):
        raise InputError(f"bad frame range '{spec}': not a frame number")
    if isinstance(spec, int):
        frames = [spec]
        text = str(spec)
    elif isinstance(spec, str):
        text = spec
        frames = []
        items = spec.replace(" ", "").replace("\t", "").split(",")
        if items == [""]:
            raise InputError(f"bad frame range '{text}': no frames")
        for item in items:
            if not item:
                raise InputError(f"bad frame range '{text}': an empty item (two commas or a trailing comma)")
            m = _ITEM.match(item)
            if not m:
                raise InputError(f"bad frame range '{text}': '{item}' is not N, A-B or A-BxSTEP")
            a = int(m.group(1))
            b = int(m.group(2)) if m.group(2) is not None else a
            step = int(m.group(3)) if m.group(3) is not None else 1
            for v in (a, b):
                if abs(v) > MAX_FRAME:
                    raise InputError(f"bad frame range '{text}': frame {v} is outside ±{MAX_FRAME}")
            if b < a:
                raise InputError(f"bad frame range '{text}': '{item}' ends before it starts")
            if step < 1:
                raise InputError(f"bad frame range '{text}': '{item}' has step {step} (must be >= 1)")
            frames.extend(range(a, b + 1, step))
    else:
        try:
            frames = [int(f) for f in spec]
        except (TypeError, ValueError):
            raise InputError(f"bad frame range '{spec!r}': not frame numbers") from None
        text = ",".join(str(f) for f in frames)
        if not frames:
            raise InputError("bad frame range '': no frames")
    for v in frames:
        if abs(v) > MAX_FRAME:
            raise InputError(f"bad frame range '{text}': frame {v} is outside ±{MAX_FRAME}")
    return sorted(set(frames))


def format_frames(frames: Sequence[int]) -> str:
    """The inverse of :func:`parse_frames`, compact: [1,2,3,5,7,9] → '1-3,5-9x2'."""
    fs = sorted(set(int(f) for f in frames))
    out, i = [], 0
    while i < len(fs):
        j = i
        if i + 1 < len(fs):
            step = fs[i + 1] - fs[i]
            while j + 1 < len(fs) and fs[j + 1] - fs[j] == step:
                j += 1
            if j - i >= 2 or (j - i == 1 and step == 1):
                out.append(f"{fs[i]}-{fs[j]}" + (f"x{step}" if step != 1 else ""))
                i = j + 1
                continue
        out.append(str(fs[i]))
        i += 1
    return ",".join(out)


# ---- output patterns -------------------------------------------------------------

_TOKEN = re.compile(r"#+|%(0?\d*)d")


def has_frame_token(pattern: Optional[PathLike]) -> bool:
    """True when ``pattern`` holds a frame token: a run of ``#`` (its length
    is the zero padding) or printf's ``%04d`` / ``%d``."""
    return pattern is not None and _TOKEN.search(os.fspath(pattern)) is not None


def frame_file(pattern: PathLike, frame: int) -> str:
    """``out/shot01.####.exr``, 7 → ``out/shot01.0007.exr``; ``%04d`` alike.
    Only the first token is replaced; a pattern without one is returned
    unchanged."""
    pattern = os.fspath(pattern)

    def sub(m):
        tok = m.group(0)
        if tok.startswith("#"):
            width = len(tok)
        else:
            width = int(m.group(1) or "0")
        return f"{int(frame):0{width}d}"
    return _TOKEN.sub(sub, pattern, count=1)


def check_pattern(pattern: str, kind: str, nframes: int) -> None:
    """Refuses an output pattern that cannot hold ``nframes`` frames of
    ``kind`` (exr, png, deep): wrong extension, no frame token for several
    frames, or a token in the folder."""
    ext = os.path.splitext(pattern)[1].lower()
    want = ".png" if kind == "png" else ".exr"
    if ext != want:
        raise InputError(f"{pattern}: the {kind.upper() if kind != 'deep' else 'deep EXR'} output must end in {want}")
    if nframes > 1 and not has_frame_token(pattern):
        raise InputError(f"{pattern}: the output has no frame token (#### or %04d) but the shot renders "
                         f"{nframes} frames; every frame would overwrite the same file")
    if _TOKEN.search(os.path.dirname(pattern)):
        raise InputError(f"{pattern}: the frame token must be in the file name, not the folder")
