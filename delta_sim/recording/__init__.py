"""Rerun recordings of a scenario: every controller's run side by side, readable back headless.

The file format (entity paths, properties, why t is stored twice, the atomic write, reading
files without footer) is described in docs/recording.md. One module per concern, in the order
data flows:

- ``layout``: entity paths, series names and styles, format constants;
- ``blueprint``: the default Rerun blueprint, laid out like the paper's figures;
- ``geometry``: MuJoCo geoms to Rerun archetypes, quaternion conversions;
- ``writer``: :func:`write_recording`;
- ``reader``: :func:`read_recording` and what it returns, the salvage of cut files;
- ``viewer``: :func:`open_viewer` (native) and ``serve_web`` (Rerun's web viewer);
- ``figures`` and ``style``: the paper's figures drawn from a recording (matplotlib, Agg) in the
  colours the viewer uses.

May import: rerun, mujoco, matplotlib, `delta_sim._types`, `delta_sim.model`, `delta_sim.plant`,
`delta_sim.sim` (the RunResult it writes) and `delta_sim.runtime` (atomic files).
"""

from __future__ import annotations

from delta_sim.recording.blueprint import make_blueprint
from delta_sim.recording.layout import (
    APPLICATION_ID,
    FORMAT,
    FORMAT_VERSION,
    TIMELINE,
    run_entity,
)
from delta_sim.recording.reader import (
    RecordingContents,
    RecordingError,
    RunSignals,
    read_recording,
)
from delta_sim.recording.viewer import open_viewer
from delta_sim.recording.writer import write_recording

__all__ = [
    "APPLICATION_ID",
    "FORMAT",
    "FORMAT_VERSION",
    "TIMELINE",
    "RecordingContents",
    "RecordingError",
    "RunSignals",
    "make_blueprint",
    "open_viewer",
    "read_recording",
    "run_entity",
    "write_recording",
]
