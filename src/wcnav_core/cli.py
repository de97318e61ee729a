"""The `wcnav` command (DESIGN.md, "CLI"): a public interface that users script.

Exit codes: 0 the command did its job (for `run`: the target reached or `--duration` ended), 2 bad input or
usage (one line on stderr), 3 hardware missing or failed, 4 `run` stopped without reaching the target, 130
Ctrl-C, 143 SIGTERM, 141 the reader of the output went away (a closed pipe, as for any Unix tool).
Heavy modules are imported inside each subcommand so that `wcnav --help` stays instant.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from .config import ConfigError, Params, apply_sets, load_profile

EXIT_OK = 0
EXIT_USAGE = 2
EXIT_HARDWARE = 3
EXIT_NOT_REACHED = 4
EXIT_SIGPIPE = 141  # 128 + SIGPIPE: what a shell reports for a Unix tool whose reader closed the pipe


class UsageError(Exception):
    """A user's mistake on the command line; printed as one line, exit 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        # argparse prints the whole usage block; one line is what scripts and users can read.
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _add_common(p: argparse.ArgumentParser, top: bool = False) -> None:
    # Subcommands suppress their defaults so that options given before the subcommand survive.
    p.add_argument(
        "--profile",
        metavar="FILE",
        default=None if top else argparse.SUPPRESS,
        help="load a parameter profile (TOML, version = 1)",
    )
    p.add_argument(
        "--set",
        dest="sets",
        action="append",
        default=[] if top else argparse.SUPPRESS,
        metavar="SECTION.KEY=VALUE",
        help="override one parameter for this run; VALUE is a TOML literal, a bare word a string "
        "(e.g. --set dvz.law=paper --set wheelchair.width=0.7)",
    )


def add_gui_arguments(p: argparse.ArgumentParser) -> None:
    """The GUI's options: the one definition behind both ``wcnav gui`` and ``python -m wcnav_app``."""
    p.add_argument(
        "scenario", nargs="?", default=None,
        help="built-in scenario name or scenario file (default: the last one used, else paper-static)",
    )
    p.add_argument("--preview", action="store_true", help="run the preview at start-up")
    p.add_argument("--screenshot", metavar="FILE.png", help="render the main window to a PNG and exit")
    p.add_argument(
        "--execute-s", type=float, metavar="S",
        help="with --screenshot: preview, then execute in the simulated world for S seconds first",
    )
    # issue 18: the operator's accessible drive screen
    p.add_argument("--operator", action="store_true",
                   help="start on the operator's screen (full screen, large tiles, switch access)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="wcnav",
        description="Autonomous wheelchair navigation with a Kinect v1: fuzzy goal tracking (FLC) and the 3D "
        "Deformable Virtual Zone (DVZ). Without a subcommand, starts the GUI on the default scenario.",
        epilog="Exit codes: 0 done (run: the target reached or --duration ended), 2 bad input or usage, "
        "3 hardware missing or failed (run: a fault stopped the chair), 4 run stopped without reaching the "
        "target, 130 Ctrl-C, 143 SIGTERM, 141 the output's reader went away.",
    )
    _add_common(parser, top=True)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("gui", help="the desktop application", description="Start the desktop application.")
    add_gui_arguments(p)
    _add_common(p)

    p = sub.add_parser("scenarios", help="list the built-in scenarios", description="List the built-in scenarios.")
    _add_common(p)

    p = sub.add_parser(
        "simulate",
        help="simulate a scenario headless",
        description="Simulate a scenario with the simulated Kinect, the same perception and navigator as the chair.",
    )
    p.add_argument("scenario", help="built-in scenario name or scenario file")
    p.add_argument("--json", metavar="FILE", help="write the run as JSON (DESIGN.md format)")
    p.add_argument("--plot", metavar="FILE.png", help="write a figure: the path from above and the wheel speeds")
    p.add_argument("--seed", type=int, default=0, help="random seed for sensor noise (default 0)")
    p.add_argument(
        "--resolution",
        default="160x120",
        metavar="WxH",
        help="simulated Kinect resolution (default 160x120, the preview's; 640x480 is the real sensor's)",
    )
    p.add_argument("--sensor-hz", type=float, default=10.0, help="simulated frame rate [Hz] (default 10)")
    p.add_argument("--quiet", action="store_true", help="print only the verdict")
    p.add_argument(
        "--reactive",
        action="store_true",
        help="the paper's reactive FLC + DVZ alone, without the route planner (for comparison)",
    )
    p.add_argument(
        "--floor-plan",
        metavar="MAP.yaml",
        help="a floor plan (ROS map_server YAML + PGM, in the scenario's frame) the planner uses from the start",
    )
    _add_common(p)

    p = sub.add_parser(
        "perceive", help="perception on one depth frame", description="Run perception on one depth frame."
    )
    p.add_argument("frame", help="depth frame (.png/.pgm/.tiff/.pcd/.npy), or a RealSense recording (.db3/.bag)")
    p.add_argument("--frame", dest="frame_index", type=int, default=0, metavar="N",
                   help="which frame of a RealSense recording (0 = the first, the default)")
    p.add_argument("--json", metavar="FILE", help="write the result as JSON")
    p.add_argument(
        "--depth-format",
        choices=("mm", "tum", "sun", "disparity11"),
        default=None,
        help="how the pixel values are encoded (guessed from the file when unambiguous, else mm)",
    )
    _add_common(p)

    p = sub.add_parser(
        "run",
        help="headless execution on a real or simulated chair",
        description="Run the live loop: sensor -> perception -> navigator -> drive link, with watchdogs. "
        "For live sensors the target is in the odometry frame of the start pose (x forward, y left); "
        "write negative values as --target=-1,2.",
    )
    p.add_argument("--sensor", required=True, help="sim[:SCENARIO] | freenect[:INDEX] | realsense[:SERIAL|:FILE.db3] | replay:PATH")
    p.add_argument("--drive", required=True, help="sim | bridge:PORT | whill:PORT")
    p.add_argument("--target", required=True, metavar="X,Y|PLACE",
                   help="target [m], or the name of a place (from --places, else the places beside the profile)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    p.add_argument("--record", metavar="FILE.mcap", help="record the session (MCAP, opens in Foxglove)")
    p.add_argument(
        "--bench-test",
        action="store_true",
        help="allow a real drive with a sensor that does not see the room (the chair is on blocks)",
    )
    # issue 18: live runs in a floor plan's frame
    p.add_argument("--floor-plan", metavar="MAP.yaml",
                   help="a floor plan (ROS map_server YAML + PGM): the planner starts from it; the target, the "
                   "places and --start are in its frame")
    p.add_argument("--start", metavar="X,Y,HEADING_DEG",
                   help="the chair's pose at the start, in the floor plan's frame [m, m, deg]")
    p.add_argument("--places", metavar="FILE", help="the places file for --target PLACE (TOML, version = 1)")
    _add_common(p)

    p = sub.add_parser(
        "commission",
        help="measure a real chair's latency and braking into its profile",
        description="Commission a real chair (README, 'Commissioning a chair'): on a clear, level 3 m stretch "
        "facing a wall 3.5 to 5 m ahead, two straight runs at two speeds, each followed by a stop, odometry and "
        "the sensor's view of the wall logged. Writes wheelchair.latency_s, wheelchair.stop_decel, "
        "commissioned = true and commissioned_on into --profile FILE (created when missing). wcnav run refuses a "
        "real drive whose profile is not commissioned.",
    )
    p.add_argument("--drive", required=True, help="bridge:PORT | whill:PORT")
    p.add_argument("--sensor", required=True, help="freenect (sees the wall ahead); sim/replay only with --bench-test")
    p.add_argument(
        "--speeds", default=None, metavar="V1,V2",
        help="the two test speeds [m/s] (default 0.4,0.7, within wheelchair.max_wheel_speed)",
    )
    p.add_argument("--log", metavar="FILE.json", help="write every run's odometry samples and wall distances")
    p.add_argument(
        "--bench-test", action="store_true",
        help="the chair on blocks: measure the wiring, but do not mark the profile commissioned",
    )
    _add_common(p)

    p = sub.add_parser(
        "bench", help="benchmarks against baselines", description="Benchmarks: speed and navigation quality."
    )
    p.add_argument(
        "--suite",
        choices=("speed", "paper", "random", "barn", "dropoffs", "people", "suspended", "deadends", "doors", "all"),
        action="append",
        default=None,
        help="which suite (repeatable; default: speed and paper)",
    )
    p.add_argument("--json", metavar="FILE", help="write the results as JSON")
    p.add_argument("--all", dest="all_worlds", action="store_true", help="barn: all 300 worlds, not the 50 test ones")
    p.add_argument(
        "--runs", type=int, default=None,
        help="random: number of worlds (default 100); barn: the first N test worlds; dropoffs: worlds per family (default 4); doors: worlds per family (default 7, each door width once)"
    )
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default: the number of cores)")
    p.add_argument("--controllers", default=None, help="comma-separated controllers (default: all)")
    _add_common(p)
    return parser


def load_params(args: argparse.Namespace) -> Params:
    params = Params()
    if getattr(args, "profile", None):
        params = load_profile(args.profile, params)
    return apply_sets(params, getattr(args, "sets", []) or [])


def write_json(path: str, data: Any) -> None:
    p = Path(path)
    try:
        tmp = p.with_name(p.name + ".tmp")
        tmp.write_text(json.dumps(data, indent=1, allow_nan=False), encoding="utf-8")
        tmp.replace(p)
    except OSError as e:
        raise UsageError(f"{p}: cannot write ({e.strerror})") from None


PLOT_SUFFIXES = (".png", ".pdf", ".svg")  # what --plot writes (matplotlib's Agg, PDF and SVG back ends)


def check_output(path: str | None, option: str, suffixes: tuple[str, ...] = ()) -> None:
    """Refuse an output file that cannot be written, before the work that would fill it (a run, a
    simulation): a wrong suffix, a folder that does not exist or is not writable. ``-`` is stdout."""
    if path is None or path == "-":
        return
    p = Path(path)
    if suffixes and p.suffix.lower() not in suffixes:
        raise UsageError(f"{option} {path}: expected a {' or '.join(suffixes)} file name")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise UsageError(f"{option} {path}: the folder {parent} does not exist")
    if p.is_dir():
        raise UsageError(f"{option} {path}: is a folder, expected a file name")
    if not os.access(parent, os.W_OK):
        raise UsageError(f"{option} {path}: the folder {parent} is not writable")


def join_negative_values(argv: list[str], options: tuple[str, ...] = ("--target",)) -> list[str]:
    """``--target -1,2`` as ``--target=-1,2``: argparse takes a value that starts with '-' (and is not a
    plain number) for an option, so the obvious spelling of a target behind the chair would be refused."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a in options and i + 1 < len(argv) and argv[i + 1].startswith("-") and argv[i + 1][1:2].isdigit():
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def parse_resolution(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise UsageError(f"--resolution {text}: expected WxH, e.g. 160x120") from None
    if not (8 <= w <= 4096 and 6 <= h <= 4096):
        raise UsageError(f"--resolution {text}: width must be 8..4096 and height 6..4096 px")
    return w, h


def parse_target(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise UsageError(f"--target {text}: expected X,Y in metres, e.g. --target 2,0 or --target=-1,2") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise UsageError(f"--target {text}: must be finite numbers")
    from .scenario import MAX_COORD_M

    if max(abs(x), abs(y)) > MAX_COORD_M:  # the planner's local map is sized for this (see scenario.py)
        raise UsageError(f"--target {text}: each coordinate must be within ±{MAX_COORD_M:g} m (what the planner's map holds)")
    return x, y


def cmd_scenarios(args: argparse.Namespace) -> int:
    from .scenario import builtin_scenarios

    items = builtin_scenarios()
    width = max(len(n) for n in items)
    for name, desc in items.items():
        print(f"{name:<{width}}  {desc}")
    return EXIT_OK


def cmd_simulate(args: argparse.Namespace, params: Params) -> int:
    from .scenario import load_scenario
    from .sim.loop import reactive_controller, simulate
    from .sim.progress import ConsoleProgress

    check_output(args.json, "--json")
    check_output(args.plot, "--plot", PLOT_SUFFIXES)
    scenario = load_scenario(args.scenario)
    resolution = parse_resolution(args.resolution)
    if not (0.5 <= args.sensor_hz <= 120):
        raise UsageError(f"--sensor-hz {args.sensor_hz}: must be between 0.5 and 120 Hz")
    factory = reactive_controller if args.reactive else None
    if args.floor_plan:
        if args.reactive:
            raise UsageError("--floor-plan: the reactive controller has no planner to use it (drop --reactive)")
        from .planner import PlanningNavigator, load_floor_plan

        plan = load_floor_plan(args.floor_plan)  # before the run: a bad file is one line, nothing simulated

        def factory(p: Params) -> PlanningNavigator:
            return PlanningNavigator(p, floor_plan=plan)

    progress = None if args.quiet else ConsoleProgress(f"simulating {scenario.name}")
    result = simulate(
        scenario, scenario.params(params), seed=args.seed, resolution=resolution, sensor_hz=args.sensor_hz,
        progress=progress, controller_factory=factory,
    )
    if progress is not None:
        progress.done()
    if args.json:
        write_json(args.json, result.to_json_dict())
    if args.plot:
        from .sim.plot import plot_result

        try:
            plot_result(result, scenario, args.plot)
        except OSError as e:
            raise UsageError(f"{args.plot}: cannot write the figure ({e.strerror})") from None
    print(result.verdict())
    return EXIT_OK


def cmd_perceive(args: argparse.Namespace, params: Params) -> int:
    from .perception.cli import perceive_main

    check_output(args.json, "--json")
    mount_given = bool(args.profile) or any(s.strip().startswith("sensor.") for s in args.sets)
    return perceive_main(args.frame, args.json, args.depth_format, params, mount_given, frame_index=args.frame_index)


def cmd_run(args: argparse.Namespace, params: Params) -> int:
    from .live import run_main

    # issue 18: a place's name or X,Y; a start pose and a floor plan (all checked before anything moves)
    from .mapframe import check_start, parse_start, resolve_target

    if "," in args.target and any(c.isdigit() for c in args.target):
        target = parse_target(args.target)  # X,Y: finite and within what the planner's map holds
    else:
        target, _place = resolve_target(args.target, args.places, getattr(args, "profile", None))
        parse_target(f"{target[0]!r},{target[1]!r}")  # a place's coordinates are held to the same bounds
    start = parse_start(args.start) if args.start else None
    plan = None
    if args.floor_plan:
        from .planner import load_floor_plan

        plan = load_floor_plan(args.floor_plan)
        if start is not None:
            check_start(plan, start, params.wheelchair)
    check_output(args.record, "--record")
    if args.duration is not None and not args.duration > 0:
        raise UsageError("--duration: must be a positive number of seconds")
    return run_main(
        sensor=args.sensor,
        drive=args.drive,
        target=target,
        duration=args.duration,
        record=args.record,
        bench_test=args.bench_test,
        params=params,
        floor_plan=plan,
        start=start,
    )


def cmd_commission(args: argparse.Namespace, params: Params) -> int:
    from .commission import commission_main

    check_output(args.log, "--log")
    speeds = None
    if args.speeds:
        try:
            speeds = tuple(float(v) for v in args.speeds.split(","))
        except ValueError:
            raise UsageError(f"--speeds {args.speeds}: expected two speeds in m/s, e.g. 0.4,0.7") from None
        if len(speeds) != 2 or not all(math.isfinite(v) for v in speeds):
            raise UsageError(f"--speeds {args.speeds}: expected two finite speeds in m/s, e.g. 0.4,0.7")
    if args.sets:
        # what commissioning writes is the profile: a --set would end up in it without anyone choosing so
        raise UsageError("commission: --set is not taken here; edit the profile, which commissioning then updates")
    return commission_main(drive=args.drive, sensor=args.sensor, profile=args.profile, params=params,
                           bench_test=args.bench_test, speeds=speeds, log=args.log)


def cmd_bench(args: argparse.Namespace, params: Params) -> int:
    from .bench.runner import bench_main

    check_output(args.json, "--json")
    suites = args.suite or ["speed", "paper"]
    if "all" in suites:
        suites = ["speed", "paper", "random", "barn", "dropoffs", "people", "suspended", "deadends", "doors"]
    if args.runs is not None and args.runs < 1:
        raise UsageError("--runs: must be at least 1")
    if args.jobs is not None and args.jobs < 1:
        raise UsageError("--jobs: must be at least 1")
    return bench_main(
        suites=suites,
        json_path=args.json,
        params=params,
        all_worlds=args.all_worlds,
        runs=args.runs,
        jobs=args.jobs,
        controllers=args.controllers.split(",") if args.controllers else None,
    )


def cmd_gui(args: argparse.Namespace, params: Params) -> int:
    screenshot = getattr(args, "screenshot", None)
    execute_s = getattr(args, "execute_s", None)
    check_output(screenshot, "--screenshot", (".png",))
    if execute_s is not None and not (execute_s > 0 and execute_s <= 600):
        raise UsageError("--execute-s: must be between 0 and 600 s of simulated execution")
    if execute_s is not None and not screenshot:
        raise UsageError("--execute-s: only with --screenshot (the window shows the execution after S seconds)")
    try:
        from wcnav_app.main import gui_main
    except ImportError as e:  # the GUI's Qt libraries are missing on this machine
        print(f"wcnav: the GUI cannot start: {e}", file=sys.stderr)
        return EXIT_HARDWARE
    return gui_main(
        scenario=getattr(args, "scenario", None),
        preview=getattr(args, "preview", False) or bool(execute_s),
        screenshot=screenshot,
        params=params,
        profile=getattr(args, "profile", None),
        execute_s=execute_s,
        operator=getattr(args, "operator", False),  # issue 18
    )


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(join_negative_values(list(sys.argv[1:] if argv is None else argv)))
    try:
        if args.command == "commission":  # its --profile may not exist yet: commissioning creates it
            return cmd_commission(args, Params())
        params = load_params(args)
        if args.command == "scenarios":
            return cmd_scenarios(args)
        if args.command == "simulate":
            return cmd_simulate(args, params)
        if args.command == "perceive":
            return cmd_perceive(args, params)
        if args.command == "run":
            return cmd_run(args, params)
        if args.command == "bench":
            return cmd_bench(args, params)
        return cmd_gui(args, params)
    except (ConfigError, UsageError) as e:
        print(f"wcnav: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("wcnav: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away (`wcnav scenarios | head`): stop quietly, as Unix tools do on SIGPIPE. Python
        # would print the error again when it flushes stdout at exit, so stdout goes to /dev/null first.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
        return EXIT_SIGPIPE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
