"""``wcnav bench``: run the asked suites, print their tables on stdout (progress on stderr), write JSON.

JSON (``--json FILE``): with one suite asked, that suite's object (the speed suite's
``{"benchmarks": [...]}``, a navigation suite's ``{"suite", "controllers", ...}``); with several
(the default ``speed`` + ``paper``, or ``--suite all``), an object keyed by suite name:
``{"speed": {...}, "paper": {...}, "random": {...}, "barn": {...}}``.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from typing import Any

from ..config import ConfigError, Params
from .navigation import SUITES, check_controllers, door_table, format_table, run_suite
from .speed import format_speed_table, run_speed

EXIT_OK = 0
EXIT_USAGE = 2


def _clean(obj: Any) -> Any:
    """JSON-safe: non-finite floats become null (the JSON has no NaN or Infinity)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


def write_json(path: str, data: Any) -> None:
    """Write atomically (a failure never leaves half a file); a bad path is one ConfigError line."""
    p = Path(path)
    tmp = p.with_name(p.name + ".tmp")
    try:
        tmp.write_text(json.dumps(_clean(data), indent=1, allow_nan=False), encoding="utf-8")
        tmp.replace(p)
    except OSError as e:
        raise ConfigError(f"{p}: cannot write ({e.strerror})") from None


def bench_main(
    suites: list[str],
    json_path: str | None,
    params: Params,
    all_worlds: bool,
    runs: int | None,
    jobs: int | None,
    controllers: list[str] | None,
) -> int:
    """Run ``suites`` (``speed`` and any of ``paper``, ``random``, ``barn``, ``dropoffs``) and report; the exit code.

    Bad requests (unknown suite or controller, unwritable JSON path, missing BARN data) raise
    :class:`ConfigError` before anything long starts, so the CLI prints one line and exits 2.
    """
    wanted = list(dict.fromkeys(suites))  # keep the order, drop repeats
    for s in wanted:
        if s != "speed" and s not in SUITES:
            raise ConfigError(f"--suite: unknown suite {s!r} (known: speed, {', '.join(SUITES)}, all)")
    names = check_controllers(controllers)
    if json_path is not None:
        parent = Path(json_path).parent
        if not parent.is_dir():
            raise ConfigError(f"--json {json_path}: no such folder {parent}")
    if "barn" in wanted:
        from .barn import default_barn_dir, load_grid

        load_grid(0, default_barn_dir())  # fails here, in one line, when the data is missing
    out: dict[str, Any] = {}
    t0 = time.perf_counter()
    for suite in wanted:
        if suite == "speed":
            result = run_speed(params)
            print(format_speed_table(result["benchmarks"]), flush=True)
        else:
            result = run_suite(suite, params, controllers=names, runs=runs, all_worlds=all_worlds, jobs=jobs)
            print(format_table(f"{suite} ({result['worlds']} worlds, {result['wall_s']:.0f} s)", result["controllers"]), flush=True)
            if suite == "doors":
                print(door_table(result["runs"]), flush=True)
        print(flush=True)
        out[suite] = result
    print(f"bench: {', '.join(wanted)} in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    if json_path is not None:
        write_json(json_path, out[wanted[0]] if len(wanted) == 1 else out)
    return EXIT_OK
