"""Depth and colour images on disk: 16-bit PNG depth (millimetres by default) and 8-bit RGB.

Writes are atomic (a temporary file in the same folder, then a rename), so a failed or
interrupted write never leaves a half-written file behind.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["read_depth_png", "write_depth_png", "write_rgb_png", "colourise_depth"]


def read_depth_png(path, depth_scale_m: float = 0.001) -> np.ndarray:
    """Read a 16-bit single-channel PNG; returns (H, W) float32 metres (0 = no measurement).

    ``depth_scale_m`` is metres per unit (0.001 for millimetres, 1/5000 for TUM RGB-D).
    Raises ``FileNotFoundError`` or ``ValueError`` (not a 16-bit depth PNG) naming the file.
    """
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"depth image: no such file {str(path)!r}")
    try:
        with Image.open(path) as image:
            image.load()
            mode = image.mode
            array = np.array(image)
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        raise ValueError(f"depth image {str(path)!r}: not a readable PNG ({exc})") from exc
    if mode not in ("I;16", "I;16B", "I;16L", "I") or array.ndim != 2:
        raise ValueError(f"depth image {str(path)!r}: expected a 16-bit single-channel PNG, got mode {mode} with shape {array.shape}")
    if array.min(initial=0) < 0 or array.max(initial=0) > 65535:
        raise ValueError(f"depth image {str(path)!r}: values outside 0..65535")
    return (array.astype(np.float64) * depth_scale_m).astype(np.float32)


def write_depth_png(path, depth_m: np.ndarray, depth_scale_m: float = 0.001) -> None:
    """Write (H, W) metres as a 16-bit PNG in units of ``depth_scale_m`` (rounded; 0 stays 0).

    Depths beyond 65535 units are an error rather than silently clipped.
    """
    depth = np.asarray(depth_m, dtype=np.float64)
    if depth.ndim != 2:
        raise ValueError(f"depth_m: expected shape (H, W), got {depth.shape}")
    if not np.all(np.isfinite(depth)) or depth.min(initial=0) < 0:
        raise ValueError("depth_m: expected finite, non-negative metres")
    units = np.rint(depth / depth_scale_m)
    if units.max(initial=0) > 65535:
        raise ValueError(f"depth_m: {depth.max():.3f} m does not fit a 16-bit PNG at {depth_scale_m} m per unit")
    from PIL import Image

    _atomic_save(Path(path), Image.fromarray(units.astype(np.uint16)))


def write_rgb_png(path, rgb: np.ndarray) -> None:
    """Write an (H, W, 3) uint8 image as PNG."""
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb: expected (H, W, 3) uint8, got {rgb.dtype} {rgb.shape}")
    from PIL import Image

    _atomic_save(Path(path), Image.fromarray(rgb, "RGB"))


def colourise_depth(depth_m: np.ndarray, near_m: float = 0.5, far_m: float = 5.0) -> np.ndarray:
    """(H, W) metres to (H, W, 3) uint8 for viewing: near warm, far cool, no measurement black."""
    d = np.asarray(depth_m, dtype=np.float64)
    t = np.clip((d - near_m) / (far_m - near_m), 0.0, 1.0)
    # A simple perceptual-ish ramp: yellow -> red -> purple -> blue.
    stops = np.array([[255, 230, 90], [240, 90, 50], [150, 40, 140], [40, 60, 170]], dtype=np.float64)
    position = t * (len(stops) - 1)
    low = np.floor(position).astype(int).clip(0, len(stops) - 2)
    frac = (position - low)[..., None]
    rgb = stops[low] * (1 - frac) + stops[low + 1] * frac
    rgb[d <= 0] = 0
    return rgb.astype(np.uint8)


def _atomic_save(path: Path, image) -> None:
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise FileNotFoundError(f"output folder {str(folder)!r} does not exist")
    fd, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as handle:
            image.save(handle, format="PNG")
        os.replace(temporary, path)
    except BaseException:
        if os.path.exists(temporary):
            os.unlink(temporary)
        raise
