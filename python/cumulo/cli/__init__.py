"""The ``cumulo`` command line: a thin layer over the Python API.

Every verb prints one line ``cumulo: error: <file>: <problem>`` and exits 2
on bad input; nothing half-written is left behind (outputs are written to a
temporary name and renamed). Ctrl-C exits 130, SIGTERM 143 (cumulo.signals).
"""
from __future__ import annotations

import argparse
import os
import sys
from typing import List, Optional

from .. import Error
from . import info as info_cmd
from . import model as model_cmd
from . import demo as demo_cmd
from . import render as render_cmd
from . import comp as comp_cmd
from . import deep as deep_cmd
from . import shot as shot_cmd
from . import color as color_cmd
from . import farm as farm_cmd
from . import usd as usd_cmd
from . import lights as lights_cmd

VERBS = {"info": info_cmd, "model": model_cmd, "render": render_cmd, "comp": comp_cmd, "deep": deep_cmd,
         "shot": shot_cmd, "farm": farm_cmd, "usd": usd_cmd, "color": color_cmd, "demo": demo_cmd,
         "lights": lights_cmd}


def make_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cumulo", description="Model, light and render volumetric clouds.")
    p.add_argument("--threads", type=int, default=0, help="limit worker threads (default: all cores)")
    sub = p.add_subparsers(dest="verb", metavar="VERB", required=True)
    for name, mod in VERBS.items():
        mod.add_parser(sub)
    return p


def main(argv: Optional[List[str]] = None) -> int:
    args = make_parser().parse_args(argv)
    from .. import signals
    signals.install()   # SIGTERM (a queue manager's stop) ends a verb like Ctrl-C
    try:
        if args.threads:
            from .. import set_threads
            if args.threads < 0:
                raise Error(f"--threads must be >= 0, got {args.threads}")
            set_threads(args.threads)
        return int(args.run(args) or 0)
    except Error as e:
        print(f"cumulo: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # `cumulo info big.vdb | head`: the reader left; not an error.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except KeyboardInterrupt as e:
        print(f"cumulo: {signals.describe(e)}; nothing written", file=sys.stderr)
        return signals.exit_code(e)


def run() -> None:
    """The ``cumulo`` command (and ``python -m cumulo``): :func:`main`, then
    exit with its code. A command stopped by Ctrl-C or SIGTERM has done its
    own cleanup by then (the march cancelled, workers stopped, temporaries
    removed, its line printed), and exits at once, without the interpreter's
    teardown: that joins the threads and processes other libraries left
    (concurrent.futures' manager thread, multiprocessing's children), and a
    queue manager that sent SIGTERM would SIGKILL a command still waiting on
    them (CPython 3.11's ProcessPoolExecutor could hang there with killed
    workers; fixed upstream only from 3.12)."""
    from .. import signals
    code = main()
    if code in signals.EXIT_CODES:
        for f in (sys.stdout, sys.stderr):
            try:
                f.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
