"""Drive links (simulated chair, bridge board, WHILL) behind one interface; see ``base``."""

from .base import (
    DriveError,
    DriveLink,
    DriveStatus,
    PortBusyError,
    drive_names,
    is_real_drive,
    open_drive,
    register_drive,
    serial_ports,
)

__all__ = ["DriveError", "DriveLink", "DriveStatus", "PortBusyError", "drive_names", "is_real_drive", "open_drive",
           "register_drive", "serial_ports"]
