"""Frame sources (simulated Kinect, libfreenect, replay) behind one interface; see ``base``."""

from .base import (
    FrameSource,
    NoDeviceError,
    SensorError,
    SourceContext,
    StreamModel,
    SyntheticSource,
    ThreadedSource,
    is_live_source,
    open_source,
    register_source,
    sensor_from_stream,
    source_names,
)

__all__ = ["FrameSource", "NoDeviceError", "SensorError", "SourceContext", "StreamModel", "SyntheticSource",
           "ThreadedSource", "is_live_source", "open_source", "register_source", "sensor_from_stream", "source_names"]
