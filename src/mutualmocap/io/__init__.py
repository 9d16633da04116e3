"""Input and output: image files (recordings and live sources come later)."""

from .images import colourise_depth, read_depth_png, write_depth_png, write_rgb_png

__all__ = ["colourise_depth", "read_depth_png", "write_depth_png", "write_rgb_png"]
