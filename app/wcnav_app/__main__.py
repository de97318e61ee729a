"""``python -m wcnav_app [SCENARIO] [--preview] [--screenshot FILE.png]`` — the same as ``wcnav gui``.

Also the entry point of the frozen bundle (packaging/wcnav.spec).
"""

from __future__ import annotations

import argparse
import sys

from wcnav_core.config import ConfigError, Params, apply_sets, load_profile


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="wcnav gui", description="wcnav desktop application")
    ap.add_argument("scenario", nargs="?", help="built-in scenario name or scenario file (default: paper-static)")
    ap.add_argument("--preview", action="store_true", help="run the preview at start-up")
    ap.add_argument("--screenshot", metavar="FILE.png", help="render the window to FILE.png and exit")
    ap.add_argument("--execute-s", type=float, metavar="S",
                    help="with --screenshot: execute in the simulated world for S seconds first")
    ap.add_argument("--profile", metavar="FILE", help="parameter profile (TOML)")
    ap.add_argument("--set", action="append", default=[], metavar="section.key=VALUE")
    # issue 18: the operator's accessible drive screen
    ap.add_argument("--operator", action="store_true",
                    help="start on the operator's screen (full screen, large tiles, switch access)")
    args = ap.parse_args(argv)
    try:
        params = load_profile(args.profile) if args.profile else Params()
        params = apply_sets(params, args.set)
    except ConfigError as e:
        print(f"wcnav gui: {e}", file=sys.stderr)
        return 2
    from .main import gui_main

    return gui_main(args.scenario, args.preview or bool(args.execute_s), args.screenshot, params,
                    execute_s=args.execute_s, operator=args.operator)


if __name__ == "__main__":
    sys.exit(main())
