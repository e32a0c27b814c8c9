"""``cumulo model INPUT -o OUT.vdb [--settings model.xml] [--preset thesis]``."""
from __future__ import annotations

import os
import sys

from .. import InputError, IoError, io, model


def add_parser(sub):
    p = sub.add_parser("model", help="model a cloud from a proxy mesh, level set or primitive")
    p.add_argument("input", help="proxy: .obj/.ply/.off mesh, a .vdb level set, a USD mesh "
                   "('stage.usd:/World/proxy'), 'builtin:cloud' (the demo), or a generated cloud type: "
                   "builtin:cumulus, builtin:congestus, builtin:stratocumulus, builtin:stratus, builtin:cirrus")
    p.add_argument("-o", "--output", required=True, help="output .vdb ('density', 'surface' and, with "
                   "advection, 'vel')")
    p.add_argument("--settings", help="model settings XML")
    p.add_argument("--preset", help="preset: thesis, none, or a cloud type (cumulus, congestus, stratocumulus, "
                   "stratus, cirrus); default thesis, or the type of a builtin:TYPE")
    g = p.add_argument_group("generated cloud types (builtin:TYPE)")
    g.add_argument("--seed", type=int, default=1, help="the proxy's and the noise's seed (default 1)")
    g.add_argument("--size", help="W,H,D in world units: width (x), height above the base (y), depth (z)")
    g.add_argument("--base-height", type=float, default=0.0, help="y of the flat base (default 0)")
    g.add_argument("--puff-scale", type=float, default=1.0, help="lobes and puffs × this (default 1)")
    g.add_argument("--wind", help="wind direction x,z or x,y,z (horizontal part used; default 1,0)")
    g.add_argument("--coverage", type=float, default=0.55, help="stratocumulus: fraction of the area under "
                   "cells, in [0, 1] (default 0.55)")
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
    return _overrides(args, s)


def _overrides(args, s: model.ModelSettings) -> model.ModelSettings:
    if args.voxel_size is not None:
        if not args.voxel_size > 0:
            raise InputError(f"--voxel-size must be > 0, got {args.voxel_size}")
        s.voxel_size = args.voxel_size
    if args.half:
        s.half_float = True
    if args.velocity_name is not None:
        s.velocity_name = args.velocity_name
    return s


def _floats(text: str, n: tuple, field: str) -> tuple:
    try:
        v = tuple(float(t) for t in text.split(","))
    except ValueError:
        raise InputError(f"{field}: expected {' or '.join(map(str, n))} comma-separated numbers, got '{text}'")
    if len(v) not in n:
        raise InputError(f"{field}: expected {' or '.join(map(str, n))} comma-separated numbers, got '{text}'")
    return v


def shape_from_args(args, type_name: str):
    """A CloudShape from builtin:TYPE and the generator's options."""
    from .. import cloudtypes
    if type_name not in cloudtypes.TYPES:
        raise InputError(f"builtin:{type_name}: unknown cloud type (types: cloud, {', '.join(cloudtypes.TYPES)})")
    size = _floats(args.size, (3,), "--size") if args.size else None
    wind = (1.0, 0.0, 0.0)
    if args.wind:
        w = _floats(args.wind, (2, 3), "--wind")
        wind = (w[0], 0.0, w[1]) if len(w) == 2 else w
    shape = cloudtypes.CloudShape(type=type_name, size=size, base_height=args.base_height,
                                  puff_scale=args.puff_scale, wind=wind, coverage=args.coverage, seed=args.seed)
    try:
        shape.validate()
    except InputError as e:
        flag = {"size": "--size", "puff_scale": "--puff-scale", "base_height": "--base-height",
                "coverage": "--coverage", "wind": "--wind"}
        msg = str(e)
        for k, v in flag.items():
            if msg.startswith(k + " "):
                msg = v + msg[len(k):]
        raise InputError(msg) from None
    return shape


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
    if args.input.startswith("builtin:") and args.input != "builtin:cloud":
        from .. import cloudtypes
        shape = shape_from_args(args, args.input[len("builtin:"):])
        if args.preset in (None, shape.type):
            src, s = cloudtypes.builtin(shape)
            if args.settings:
                s = model.load_settings(args.settings, base=s)
            args.preset, args.settings = None, None
            s = _overrides(args, s)
        else:
            s = settings_from_args(args)
            src = cloudtypes.proxy(shape)
    else:
        s = settings_from_args(args)
        src = resolve_source(args.input)
    cloud = model.build(src, s, progress=lambda m: print(f"cumulo model: {m}", file=sys.stderr))
    io.write_vdb(out, cloud.grids())
    vel = f", {cloud.velocity.name} (the advection's flow)" if cloud.velocity is not None else ""
    print(f"wrote {out}: density {cloud.density.active_voxel_count:,} active voxels, "
          f"voxel {cloud.voxel_size:.4g}{vel}")
    return 0
