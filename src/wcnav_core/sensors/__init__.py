"""Frame sources (simulated Kinect, libfreenect, replay) behind one interface; see ``base``."""

from .base import (
    FrameSource,
    NoDeviceError,
    SensorError,
    SourceContext,
    SyntheticSource,
    ThreadedSource,
    is_live_source,
    open_source,
    register_source,
    source_names,
)

__all__ = ["FrameSource", "NoDeviceError", "SensorError", "SourceContext", "SyntheticSource", "ThreadedSource",
           "is_live_source", "open_source", "register_source", "source_names"]
