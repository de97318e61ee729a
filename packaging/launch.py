"""Entry point of the frozen bundle: the same as ``wcnav gui`` (``python -m wcnav_app``)."""

import sys

from wcnav_app.__main__ import main

if __name__ == "__main__":
    sys.exit(main())
