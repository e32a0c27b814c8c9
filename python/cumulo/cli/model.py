"""``cumulo model INPUT -o OUT.vdb [--settings model.xml] [--preset thesis]``."""
from __future__ import annotations

import os
import sys
import time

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
    g.add_argument("--coverage", type=float, help="stratocumulus: fraction of the area under cells, in [0, 1] "
                   "(default 0.75); builtin:field: under clouds (default 0.2)")
    f = p.add_argument_group("cloud fields (builtin:field)")
    f.add_argument("--field-type", default="cumulus", help="the clouds' type: cumulus or congestus")
    f.add_argument("--area", help="W,D of the field in world units (default 150,150)")
    f.add_argument("--count", type=int, help="this many clouds (default: as many as --coverage needs)")
    f.add_argument("--size-range", help="smallest,largest cloud × --size (default 0.4,1.6; sizes drawn from a "
                   "power law N(D) ∝ D^-1.7)")
    f.add_argument("--chunks", action="store_true", help="one VDB per cloud (-o with a #### token) for deep "
                   "compositing, instead of one grid")
    p.add_argument("--voxel-size", type=float, help="world units (default: longest side / 200)")
    p.add_argument("--half", action="store_true", help="save as half float")
    p.add_argument("--frames", help="a frame range (1-48): model the first frame, evolve it through the rest "
                   "(-o with a #### token)")
    p.add_argument("--fps", type=float, default=24.0, help="frames per second for --frames (default 24)")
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
        raise InputError(f"builtin:{type_name}: unknown cloud type (types: cloud, field, "
                         f"{', '.join(cloudtypes.TYPES)})")
    size = _floats(args.size, (3,), "--size") if args.size else None
    wind = (1.0, 0.0, 0.0)
    if args.wind:
        w = _floats(args.wind, (2, 3), "--wind")
        wind = (w[0], 0.0, w[1]) if len(w) == 2 else w
    cov = {} if args.coverage is None else {"coverage": args.coverage}
    shape = cloudtypes.CloudShape(type=type_name, size=size, base_height=args.base_height,
                                  puff_scale=args.puff_scale, wind=wind, seed=args.seed, **cov)
    try:
        shape.validate()
    except InputError as e:
        raise _flagged(e) from None
    return shape


def resolve_source(text: str):
    if text in ("builtin:cloud", "builtin"):
        return model.default_source()
    from ..usd import split_prim_path
    usd_prim = split_prim_path(text)
    if not os.path.exists(usd_prim[0] if usd_prim else text):
        raise IoError(f"{usd_prim[0] if usd_prim else text}: no such file")
    return text


def _flagged(e: InputError) -> InputError:
    flag = {"size": "--size", "puff_scale": "--puff-scale", "base_height": "--base-height", "coverage": "--coverage",
            "wind": "--wind", "area": "--area", "count": "--count", "size_range": "--size-range",
            "field type": "--field-type"}
    msg = str(e)
    for k, v in flag.items():
        if msg.startswith(k + " "):
            return InputError(v + msg[len(k):])
    return e


def run_field(args) -> int:
    from .. import cloudtypes, frames
    out = args.output
    if args.chunks and not frames.has_frame_token(out):
        raise InputError(f"{out}: --chunks writes one file per cloud: -o needs a #### token (field.####.vdb)")
    if not args.chunks and frames.has_frame_token(out):
        raise InputError(f"{out}: a #### token in -o needs --chunks (one file per cloud)")
    for flag in ("settings", "preset"):
        if getattr(args, flag):
            raise InputError(f"--{flag}: a field uses its type's preset (--field-type)")
    shape = shape_from_args(args, args.field_type if args.field_type in cloudtypes.TYPES else "cumulus")
    kw = {}
    if args.area:
        kw["area"] = _floats(args.area, (2,), "--area")
    if args.size_range:
        kw["size_range"] = _floats(args.size_range, (2,), "--size-range")
    field = cloudtypes.FieldShape(type=args.field_type, coverage=0.2 if args.coverage is None else args.coverage,
                                  count=args.count, size=shape.size, base_height=shape.base_height,
                                  puff_scale=shape.puff_scale, wind=shape.wind, seed=shape.seed, **kw)
    try:
        field.validate()
    except InputError as e:
        raise _flagged(e) from None
    if args.voxel_size is not None and not args.voxel_size > 0:
        raise InputError(f"--voxel-size must be > 0, got {args.voxel_size}")
    say = lambda m: print(f"cumulo model: {m}", file=sys.stderr)  # noqa: E731
    t0 = time.perf_counter()
    clouds = cloudtypes.build_field(field, args.voxel_size, velocity_name="vel" if args.velocity_name is None
                                    else args.velocity_name, progress=say)
    if args.chunks:
        for i, (_, _, c) in enumerate(clouds):
            io.write_vdb(frames.frame_file(out, i + 1), c.grids())
        print(f"wrote {len(clouds)} chunks {out}: {sum(c.density.active_voxel_count for *_, c in clouds):,} "
              f"density voxels in all ({time.perf_counter() - t0:.1f} s)")
        return 0
    grids = cloudtypes.merge_field(clouds)
    io.write_vdb(out, grids)
    print(f"wrote {out}: a field of {len(clouds)} {field.type}, density {grids[0].active_voxel_count:,} active "
          f"voxels ({time.perf_counter() - t0:.1f} s)")
    return 0


def run(args) -> int:
    out = args.output
    if not out.lower().endswith(".vdb"):
        raise InputError(f"{out}: output must be a .vdb file")
    folder = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(folder):
        raise IoError(f"{out}: folder '{folder}' does not exist")
    frames = None
    if args.frames is not None:
        from .. import frames as fr
        frames = fr.parse_frames(args.frames)
        if len(frames) > 1 and not fr.has_frame_token(out):
            raise InputError(f"{out}: --frames {args.frames} writes {len(frames)} files: -o needs a frame token "
                             "(cloud.####.vdb)")
        if not (args.fps > 0 and args.fps < 1e6):
            raise InputError(f"--fps must be a number > 0, got {args.fps}")
    if args.input == "builtin:field":
        if frames is not None:
            raise InputError("--frames: a field evolves cloud by cloud; model its chunks instead")
        return run_field(args)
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
        used = [f for f, v in (("--seed", args.seed != 1), ("--size", args.size),
                               ("--puff-scale", args.puff_scale != 1), ("--wind", args.wind),
                               ("--coverage", args.coverage is not None), ("--base-height", args.base_height != 0))
                if v]
        if used:
            raise InputError(f"{', '.join(used)}: only for a generated cloud (builtin:TYPE or builtin:field), not "
                             f"{args.input}")
        s = settings_from_args(args)
        src = resolve_source(args.input)
    if frames is not None:
        from .. import frames as fr
        say = lambda m: print(f"cumulo model: {m}", file=sys.stderr)  # noqa: E731
        costs = []
        for f, grids, seconds in model.build_frames(src, s, frames, args.fps, progress=say):
            io.write_vdb(fr.frame_file(out, f), grids)
            costs.append(seconds)
        later = f"; each later frame {sum(costs[1:]) / len(costs[1:]):.2f} s" if len(costs) > 1 else ""
        print(f"wrote {len(frames)} frames {out}: the first modelled in {costs[0]:.2f} s{later}")
        return 0
    cloud = model.build(src, s, progress=lambda m: print(f"cumulo model: {m}", file=sys.stderr))
    io.write_vdb(out, cloud.grids())
    vel = f", {cloud.velocity.name} (the advection's flow)" if cloud.velocity is not None else ""
    print(f"wrote {out}: density {cloud.density.active_voxel_count:,} active voxels, "
          f"voxel {cloud.voxel_size:.4g}{vel}")
    return 0
