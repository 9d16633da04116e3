"""Self-contained HTML reports (the demo's and the paper experiment's): one file, the figures
embedded as PNG data, no scripts and no links, so it opens anywhere and can be mailed."""

from __future__ import annotations

import base64
import html
from pathlib import Path

__all__ = ["page_head", "embedded_figure"]

_STYLE = """body { font-family: sans-serif; max-width: 70em; margin: 2em auto; padding: 0 1em; line-height: 1.45; color: #222; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.85em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.5em; text-align: left; vertical-align: top; }
th { background: #f2f2f2; }
figure { margin: 1.5em 0; } img { max-width: 100%; }
figcaption { font-size: 0.9em; color: #444; }
.yes { color: #1e8449; font-weight: bold; } .no { color: #b03a2e; font-weight: bold; }"""


def page_head(title: str) -> str:
    """The document's start, up to and including ``<body>``."""
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">\n<title>{html.escape(title)}</title>\n'
            f"<style>\n{_STYLE}\n</style></head><body>")


def embedded_figure(path: Path, caption: str) -> str:
    """A ``<figure>`` with the PNG at ``path`` inside the page."""
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return (f'<figure><img alt="{html.escape(Path(path).name)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")
