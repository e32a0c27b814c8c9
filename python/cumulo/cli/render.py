"""``cumulo render settings.xml [-o out.exr] [--png out.png] [--set name=value ...]``, and
``cumulo render FILE.vdb [-o out.exr] [--png out.png] [--grid NAME]``: a quick look at any VDB
(cumulo.render.quick_look frames it and lights it)."""
from __future__ import annotations

import sys

from .. import render as rn


def add_parser(sub):
    p = sub.add_parser("render", help="render a volume with lights and DSMs to EXR and PNG")
    p.add_argument("settings", help="render settings XML, or a .vdb file for a quick look")
    p.add_argument("--grid", help="quick look: the float grid to render (default: the first fog volume)")
    p.add_argument("-o", "--output", help="EXR output (overrides <output exr>)")
    p.add_argument("--png", help="PNG preview (overrides <output png>)")
    p.add_argument("--deep", help="deep EXR output (overrides <output deep>)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override a setting: camera.width=320, settings.K=4, light.key.intensity=2")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run)


def progress_bar(quiet: bool):
    """A tqdm bar over tiles on stderr (off when not a terminal)."""
    if quiet:
        return None, lambda: None
    from tqdm import tqdm
    bar = tqdm(total=0, unit="tile", file=sys.stderr, disable=None, leave=False)

    def update(done, total):
        if bar.total != total:
            bar.total = total
        bar.n = done
        bar.refresh()
    return update, bar.close


def run(args) -> int:
    from .. import InputError
    say = lambda m: print(f"cumulo render: {m}", file=sys.stderr)  # noqa: E731
    if args.settings.lower().endswith(".vdb"):
        scene = rn.apply_overrides(rn.quick_look(args.settings, grid=args.grid, log=say), args.set)
        if not args.output and not args.png and not args.deep:
            import os
            args.png = os.path.splitext(os.path.basename(args.settings))[0] + ".png"
    elif args.grid:
        raise InputError(f"{args.settings}: --grid is for a quick look at a .vdb file (the XML's <volume grid=...> "
                         "names the grid)")
    else:
        scene = rn.apply_overrides(rn.load_scene(args.settings), args.set)
    if args.output:
        scene.exr = args.output
    if args.png:
        scene.png = args.png
    if args.deep:
        scene.deep = args.deep
    if not scene.exr and not scene.png and not scene.deep:
        raise InputError(f"{args.settings}: no output (give <output exr=...> or -o)")
    update, close = progress_bar(args.quiet)
    try:
        result = rn.render(scene, progress=update, log=say)
    finally:
        close()
    for path in rn.write_outputs(result, exr=scene.exr, png=scene.png, deep=scene.deep):
        print(f"wrote {path}")
    return 0
