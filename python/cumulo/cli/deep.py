"""``cumulo deep flatten|merge|holdout|depth``: deep EXR compositing."""
from __future__ import annotations

import argparse

from .. import InputError
from .. import comp as cp

HELP = """\
Deep EXR compositing on OpenImageIO (the cumulo.comp functions of the same
names: deep_flatten, deep_merge, deep_flatten_held_out, depth).

  cumulo deep flatten IN.exr OUT.exr [--png OUT.png]
  cumulo deep merge A.exr B.exr [C.exr ...] -o OUT.exr [--occlusion-cull]
  cumulo deep holdout SRC.exr HOLDOUT.exr -o OUT.exr
  cumulo deep depth IN.exr -o OUT.exr [--normalized]

Images are taken over their display window. Deep inputs are read as
R, G, B, A, Z, ZBack first (no ZBack: ZBack = Z; no R, G, B: black) and
tidied; deep outputs are written with deepImageState = TIDY. merge writes a
deep EXR and needs the same display window and channels in every input.
holdout writes a *flat* EXR: SRC seen through HOLDOUT, each SRC sample
weighted by HOLDOUT's transmittance at its depth, so every HOLDOUT sample,
not only opaque ones, holds out volumetrically (like Nuke's DeepHoldout;
cumulo.comp.deep_flatten_held_out).
depth takes a flat EXR's Z or a deep EXR's flattened Z and writes Z, A
(Z = 0 where A = 0), or with --normalized Y, A: Y = (zmax - z) / (zmax - zmin),
1 at the nearest covered depth, 0 at the farthest and where A = 0.
"""


def add_parser(sub):
    p = sub.add_parser("deep", help="flatten, merge and hold out deep EXRs; depth maps",
                       description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    ops = p.add_subparsers(dest="op", metavar="OP", required=True)

    f = ops.add_parser("flatten", help="deep EXR -> flat EXR (front-to-back over)")
    f.add_argument("input", help="deep EXR")
    f.add_argument("output", nargs="?", help="flat EXR output")
    f.add_argument("-o", "--output", dest="output_opt", metavar="OUT", help="flat EXR output (or give it second)")
    f.add_argument("--png", help="PNG preview of the flattened image")
    f.set_defaults(run=run_flatten)

    m = ops.add_parser("merge", help="merge deep EXRs into one")
    m.add_argument("inputs", nargs="+", help="two or more deep EXRs")
    m.add_argument("-o", "--output", required=True, help="deep EXR output")
    m.add_argument("--occlusion-cull", action="store_true",
                   help="drop samples behind a sample of alpha >= 1")
    m.set_defaults(run=run_merge)

    h = ops.add_parser("holdout",
                       help="flat EXR of SRC held out by HOLDOUT (volumetric, like Nuke's DeepHoldout)",
                       description="Writes the flat image of SRC seen through HOLDOUT: each SRC sample weighted "
                                   "by HOLDOUT's transmittance at its depth. Every HOLDOUT sample holds out, "
                                   "volumetrically, not only opaque ones (cumulo.comp.deep_flatten_held_out).")
    h.add_argument("source", metavar="SRC", help="deep EXR to hold out")
    h.add_argument("holdout", metavar="HOLDOUT", help="deep EXR whose samples (any alpha) hold it out")
    h.add_argument("-o", "--output", required=True, help="flat EXR output (float)")
    h.set_defaults(run=run_holdout)

    d = ops.add_parser("depth", help="depth map for defocus from a flat or deep EXR")
    d.add_argument("input", help="flat EXR with Z, or a deep EXR")
    d.add_argument("-o", "--output", required=True, help="EXR output")
    d.add_argument("--normalized", action="store_true",
                   help="write Y = (zmax - z) / (zmax - zmin): 1 nearest, 0 farthest and empty")
    d.set_defaults(run=run_depth)


def run_flatten(args) -> int:
    if args.output and args.output_opt and args.output != args.output_opt:
        raise InputError(f"deep flatten: two outputs given ({args.output}, {args.output_opt})")
    out = args.output or args.output_opt
    if not out:
        raise InputError("deep flatten: no output (cumulo deep flatten IN.exr OUT.exr)")
    cp.deep_flatten(args.input, out, png=args.png)
    print(f"wrote {out}")
    if args.png:
        print(f"wrote {args.png}")
    return 0


def run_merge(args) -> int:
    if len(args.inputs) < 2:
        raise InputError(f"deep merge needs at least two inputs, got {len(args.inputs)}")
    cp.deep_merge(args.inputs, args.output, occlusion_cull=args.occlusion_cull)
    print(f"wrote {args.output}")
    return 0


def run_holdout(args) -> int:
    cp.deep_flatten_held_out(args.source, args.holdout, args.output)
    print(f"wrote {args.output}")
    return 0


def run_depth(args) -> int:
    cp.depth(args.input, args.output, normalized=args.normalized)
    print(f"wrote {args.output}")
    return 0
