"""Entry point of the frozen bundle: the same as ``wcnav gui`` (``python -m wcnav_app``)."""

import multiprocessing
import sys

from wcnav_app.__main__ import main

if __name__ == "__main__":
    # the preview and execution run in child processes (a fork server): a frozen program must let
    # multiprocessing take over when it is started as one of them
    multiprocessing.freeze_support()
    sys.exit(main())
