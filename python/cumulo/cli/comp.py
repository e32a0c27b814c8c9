"""``cumulo comp IN.exr -o OUT.exr [--png OUT.png] [--plate PLATE] --pass NAME=R,G,B[@I] ...``."""
from __future__ import annotations

import argparse

from .. import comp as cp

HELP = """\
Recolour and rescale the light passes (<name>.R/.G/.B) of a flat EXR from
`cumulo render` and sum them into a new beauty (premultiplied; alpha is the
render's A). Passes without --pass keep their colour.

--pass NAME=R,G,B[@INTENSITY]   multiply pass NAME by (R, G, B) x INTENSITY
--pass NAME=@INTENSITY          only rescale it
  e.g.  --pass key=1,0.9,0.6@1.2 --pass fill=0.3,0.4,0.8 --pass rim=@0

An image without light passes is read as the thesis's RGB pack (three lights
as pure R, G, B): its passes are named R, G and B (--pass R=1,0.8,0.6 ...).

Output channels: R, G, B, A, the graded <pass>.R/G/B, and Z; a float EXR.
With --plate (an OpenEXR, HDR, PNG, TIFF or JPEG image; stretched to the
render's size if it differs) the beauty is placed over it. Colours
(docs/color.md): the render's working space is the one its EXR names
(cumulo/working_space), or --working-space; the plate is converted into it
from --plate-colorspace (default: the space its file names, else sRGB for
8/16-bit files); the PNG goes through the OCIO
config's --display and --view (`cumulo color` lists them).
"""


def add_parser(sub):
    p = sub.add_parser("comp", help="regrade light passes into a new beauty, optionally over a plate",
                       description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("input", help="flat EXR with light passes (or an RGB pack)")
    p.add_argument("-o", "--output", required=True, help="EXR output")
    p.add_argument("--png", help="PNG preview (through --display/--view, over --background)")
    p.add_argument("--plate", help="background plate image (PNG, EXR, JPEG, TIFF ...)")
    p.add_argument("--plate-colorspace", default="", metavar="SPACE",
                   help="the plate's OCIO colour space (default: what its file says, else sRGB for 8/16-bit)")
    p.add_argument("--working-space", default=None, metavar="SPACE",
                   help="the render's working space (default: the one its EXR names, else lin_rec709)")
    p.add_argument("--display", default="", help="OCIO display of the PNG (default: the config's)")
    p.add_argument("--view", default="", help="OCIO view of the PNG (default: the display's)")
    p.add_argument("--pass", dest="grades", action="append", default=[], metavar="NAME=R,G,B[@I]",
                   help="grade of one pass (repeat for more)")
    p.add_argument("--background", default="0,0,0", metavar="R,G,B",
                   help="colour behind the PNG preview, in the working space (default 0,0,0)")
    p.set_defaults(run=run)


def _color(text: str):
    try:
        v = tuple(float(x) for x in text.split(","))
    except ValueError:
        v = ()
    if len(v) != 3:
        from .. import InputError
        raise InputError(f"--background {text}: expected R,G,B")
    return v


def run(args) -> int:
    grades = [cp.parse_grade(g) for g in args.grades]
    cp.regrade(args.input, grades, plate=args.plate, exr=args.output, png=args.png,
            background=_color(args.background), plate_colorspace=args.plate_colorspace,
            working_space=args.working_space, display=args.display, view=args.view)
    print(f"wrote {args.output}")
    if args.png:
        print(f"wrote {args.png}")
    return 0
