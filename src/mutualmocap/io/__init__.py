"""Input and output: image files and recordings (live sources come later)."""

from .images import colourise_depth, read_depth_png, write_depth_png, write_rgb_png
from .recording import RecordingWriter, open_recording

__all__ = ["RecordingWriter", "colourise_depth", "open_recording", "read_depth_png", "write_depth_png",
           "write_rgb_png"]
