"""Reading back what the 3D view drew (a helper of the gui3d tests)."""

from __future__ import annotations

import numpy as np
from PySide6.QtGui import QImage


def pixels(img: QImage) -> np.ndarray:
    """The picture as an (H, W, 3) int array of RGB values (a copy, safe to compare and subtract)."""
    img = img.convertToFormat(QImage.Format.Format_RGBA8888)
    arr = np.frombuffer(img.constBits(), dtype=np.uint8, count=img.sizeInBytes())
    return arr.reshape(img.height(), img.bytesPerLine() // 4, 4)[:, : img.width(), :3].astype(int)
