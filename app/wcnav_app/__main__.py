"""``python -m wcnav_app [SCENARIO] [options]``: exactly ``wcnav gui [SCENARIO] [options]``.

One parser for both (``wcnav_core.cli.add_gui_arguments``): this module hands its arguments to the ``wcnav``
command's ``gui`` subcommand. Also the entry point of the frozen bundle (packaging/launch.py).
"""

from __future__ import annotations

import sys

from wcnav_core.cli import main as cli_main


def main(argv: list[str] | None = None) -> int:
    return cli_main(["gui", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
