"""Open a recording in the Rerun viewer."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

__all__ = ["open_viewer"]


def open_viewer(path: Path) -> None:
    """Open the recording in the Rerun viewer that rerun-sdk ships (a separate process; returns
    at once). Needs a display; never called by the tests."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no recording at {path}")
    subprocess.Popen([sys.executable, "-m", "rerun", str(path)])
