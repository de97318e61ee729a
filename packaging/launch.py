"""Entry point of the frozen bundle: the same as ``wcnav gui`` (``python -m wcnav_app``)."""

import multiprocessing
import sys

from wcnav_app.__main__ import main

if __name__ == "__main__":
    # the preview and execution run in child processes (a fork server): a frozen program must let
    # multiprocessing take over when it is started as one of them
    multiprocessing.freeze_support()
    if len(sys.argv) > 1 and sys.argv[1] == "--wcnav-driver-child":
        # a camera driver's child process (wcnav_core.sensors.driverproc.child_command)
        from wcnav_core.sensors.driverproc import child_main

        sys.exit(child_main(sys.argv[2:]))
    sys.exit(main())
