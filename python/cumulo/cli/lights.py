"""``cumulo lights auto``: interior lights that place themselves
(cumulo.autolights)."""
from __future__ import annotations

import argparse
import os

HELP = """\
Place COUNT interior point lights inside a cloud, for the thesis's
single-scatter workflow: in the key light's shadow, at least DEPTH transport
mean free paths inside the cloud, clustered where the key's multiple
scattering is, with intensities fitted to it (cumulo.autolights). SOURCE is
a render-settings file (its volume, K and the light named by --key) or a
.vdb with --direction (and --K, --intensity, --color). Writes a .csv or .ply
points file; render it with
  <lights_file file="lights.csv" prefix="auto" dsm_k="D" box_voxel_size="0.3"/>
(D the dsm_k it printed).
"""


def _vec(s: str):
    parts = s.replace(",", " ").split()
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"'{s}' is not three numbers")
    try:
        return tuple(float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{s}' is not three numbers") from None


def add_parser(sub):
    p = sub.add_parser("lights", help="interior lights that place themselves (lights auto)",
                       description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    verbs = p.add_subparsers(dest="lights_verb", metavar="VERB", required=True)
    a = verbs.add_parser("auto", help="place interior lights from the key light's shadow and scattering",
                         description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    a.add_argument("source", help="a render-settings .xml (with --key) or a .vdb (with --direction)")
    a.add_argument("-o", "--output", required=True, help="the points file to write (.csv or .ply)")
    a.add_argument("--key", default="key", help="the key light's name in the settings file (default: key)")
    a.add_argument("--direction", type=_vec,
                   help="a .vdb's key light: the way its light travels (--direction=-0.5,-0.7,-0.4)")
    a.add_argument("--K", type=float, default=8.0, help="a .vdb's extinction K (default 8)")
    a.add_argument("--intensity", type=float, default=1.0, help="a .vdb's key intensity (default 1)")
    a.add_argument("--color", type=_vec, default=(1.0, 1.0, 1.0), help="a .vdb's key colour")
    a.add_argument("--grid", default="density", help="a .vdb's density grid (default: density)")
    a.add_argument("--count", type=int, default=6, help="how many lights (default 6)")
    a.add_argument("--depth", type=float, default=1.0, help="transport mean free paths inside (default 1)")
    a.add_argument("--dsm-k", type=float, default=None, help="the lights' shadow K (default: K/4)")
    a.add_argument("--box-voxel-size", type=float, default=0.3, help="their box DSMs' voxel (default 0.3)")
    a.add_argument("--seed", type=int, default=1)
    a.set_defaults(run=run)


def run(args) -> int:
    from .. import autolights, render as rn
    from .._core import InputError
    src = os.fspath(args.source)
    if src.lower().endswith(".xml"):
        scene = rn.load_scene(src)
        lights = [L for L in scene.lights if L.name == args.key]
        if not lights:
            raise InputError(f"{src}: no light named '{args.key}' (lights: "
                             f"{', '.join(L.name for L in scene.lights)})")
        key = lights[0]
        if key.type != "distant":
            raise InputError(f"{src}: light '{args.key}' is a {key.type} light; the key must be distant")
        if not isinstance(scene.volume, str):
            raise InputError(f"{src}: the scene's volume is not a file")
        volume, grid, K = scene.volume, scene.grid, scene.settings.K
        direction, intensity, color = key.direction, key.intensity, key.color
    else:
        if args.direction is None:
            raise InputError(f"{src}: a .vdb needs --direction (the key light's travel direction)")
        volume, grid, K = src, args.grid, args.K
        direction, intensity, color = args.direction, args.intensity, args.color
    out = os.fspath(args.output)
    if os.path.splitext(out)[1].lower() not in (".csv", ".ply"):
        raise InputError(f"{out}: write a .csv or a .ply points file")
    result = autolights.auto_lights(volume, direction, K=K, count=args.count, intensity=intensity, color=color,
                                    depth=args.depth, dsm_k=args.dsm_k, box_voxel_size=args.box_voxel_size,
                                    grid=grid, seed=args.seed, log=print)
    autolights.write_lights(result, out)
    print(f"wrote {out}: {len(result.intensities)} lights; render them with <lights_file file=\"{out}\" "
          f"prefix=\"auto\" dsm_k=\"{result.dsm_k:g}\" box_voxel_size=\"{result.box_voxel_size:g}\"/>")
    return 0
