"""Reading benchmark images: a benchmark on a subset of its data is not comparable, so a bad file is an error."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..data.coco import read_rgb
from ..errors import DataError, MissingResourceError

__all__ = ["load_rgb", "file_source"]


def file_source(path: str | Path) -> str:
    """What identifies an image file's content for the feature cache: resolved path, size and mtime."""
    p = Path(path)
    try:
        st = p.stat()
    except OSError:
        return str(p)
    return f"{p.resolve()}:{st.st_size}:{st.st_mtime_ns}"


def load_rgb(path: str | Path) -> np.ndarray:
    """``(H,W,3)`` uint8 RGB of ``path`` (grayscale, RGBA and 16-bit converted); a clear error otherwise."""
    path = Path(path)
    if not path.is_file():
        raise MissingResourceError(f"image not found: {path}")
    img = read_rgb(path)
    if img is None:
        raise DataError(f"cannot decode image {path} (empty, corrupt or unsupported format)")
    return img
