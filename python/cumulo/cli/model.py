"""``cumulo model INPUT -o OUT.vdb [--settings model.xml] [--preset thesis]``."""
from __future__ import annotations

import os
import sys

from .. import InputError, IoError, io, model


def add_parser(sub):
    p = sub.add_parser("model", help="model a cloud from a proxy mesh, level set or primitive")
    p.add_argument("input", help="proxy: .obj/.ply/.off mesh, a .vdb level set, a USD mesh "
                   "('stage.usd:/World/proxy'), or 'builtin:cloud'")
    p.add_argument("-o", "--output", required=True, help="output .vdb ('density', 'surface' and, with "
                   "advection, 'vel')")
    p.add_argument("--settings", help="model settings XML")
    p.add_argument("--preset", help="preset (thesis, none); default thesis")
    p.add_argument("--voxel-size", type=float, help="world units (default: longest side / 200)")
    p.add_argument("--half", action="store_true", help="save as half float")
    p.add_argument("--velocity-name", help="the advection's velocity grid: vel (default; Houdini, Karma, "
                   "Arnold), velocity (Blender), or '' for none")
    p.set_defaults(run=run)


def settings_from_args(args) -> model.ModelSettings:
    if args.settings:
        # an explicit --preset wins over the file's preset attribute
        s = model.load_settings(args.settings, base=model.preset("thesis"), preset_name=args.preset)
    else:
        s = model.preset(args.preset or "thesis")
    if args.voxel_size is not None:
        if not args.voxel_size > 0:
            raise InputError(f"--voxel-size must be > 0, got {args.voxel_size}")
        s.voxel_size = args.voxel_size
    if args.half:
        s.half_float = True
    if args.velocity_name is not None:
        s.velocity_name = args.velocity_name
    return s


def resolve_source(text: str):
    if text in ("builtin:cloud", "builtin"):
        return model.default_source()
    from ..usd import split_prim_path
    usd_prim = split_prim_path(text)
    if not os.path.exists(usd_prim[0] if usd_prim else text):
        raise IoError(f"{usd_prim[0] if usd_prim else text}: no such file")
    return text


def run(args) -> int:
    out = args.output
    if not out.lower().endswith(".vdb"):
        raise InputError(f"{out}: output must be a .vdb file")
    folder = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(folder):
        raise IoError(f"{out}: folder '{folder}' does not exist")
    s = settings_from_args(args)
    src = resolve_source(args.input)
    cloud = model.build(src, s, progress=lambda m: print(f"cumulo model: {m}", file=sys.stderr))
    io.write_vdb(out, cloud.grids())
    vel = f", {cloud.velocity.name} (the advection's flow)" if cloud.velocity is not None else ""
    print(f"wrote {out}: density {cloud.density.active_voxel_count:,} active voxels, "
          f"voxel {cloud.voxel_size:.4g}{vel}")
    return 0
