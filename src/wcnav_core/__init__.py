"""wcnav core: headless navigation for an electric wheelchair with a Kinect v1 (no Qt here)."""

__version__ = "0.1.0"
