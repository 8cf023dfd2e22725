"""Checks that a PNG holds a drawn figure, independent of the encoder's byte count (which varies
with matplotlib, libpng and zlib versions)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib import image

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def assert_drawn_png(path: Path, min_side_px: int = 200, min_ink: float = 0.01) -> None:
    """``path`` is a PNG of at least ``min_side_px`` on each side in which at least the share
    ``min_ink`` of the pixels differ from the background (its most common colour)."""
    assert path.read_bytes()[:8] == PNG_SIGNATURE, path
    pixels = image.imread(path)
    height, width = pixels.shape[:2]
    assert min(height, width) >= min_side_px, (path, pixels.shape)
    flat = pixels.reshape(height * width, -1)
    colours, counts = np.unique(flat, axis=0, return_counts=True)
    background = colours[np.argmax(counts)]
    ink = np.any(flat != background, axis=1).mean()
    assert ink >= min_ink, f"{path}: only {ink:.2%} of the pixels are drawn"
