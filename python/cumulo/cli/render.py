"""``cumulo render settings.xml [-o out.exr] [--png out.png] [--set name=value ...]``."""
from __future__ import annotations

import sys

from .. import render as rn


def add_parser(sub):
    p = sub.add_parser("render", help="render a volume with lights and DSMs to EXR and PNG")
    p.add_argument("settings", help="render settings XML")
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
    scene = rn.apply_overrides(rn.load_scene(args.settings), args.set)
    if args.output:
        scene.exr = args.output
    if args.png:
        scene.png = args.png
    if args.deep:
        scene.deep = args.deep
    if not scene.exr and not scene.png and not scene.deep:
        from .. import InputError
        raise InputError(f"{args.settings}: no output (give <output exr=...> or -o)")
    update, close = progress_bar(args.quiet)
    try:
        result = rn.render(scene, progress=update, log=lambda m: print(f"cumulo render: {m}", file=sys.stderr))
    finally:
        close()
    for path in rn.write_outputs(result, exr=scene.exr, png=scene.png, deep=scene.deep):
        print(f"wrote {path}")
    return 0
