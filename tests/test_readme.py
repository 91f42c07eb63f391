"""The README's "From Python" example, run as a user would from the root of a clone: the
fenced block after <!-- readme:python -->, executed in a fresh interpreter in a temporary copy
of the scenarios, its printout checked against the files it writes and the paper's ordering."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from delta_sim import metrics_of, read_recording

ROOT = Path(__file__).parent.parent
MARKER = "<!-- readme:python -->"


def readme_block(marker: str = MARKER) -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    match = re.search(re.escape(marker) + r"\s*```python\n(.*?)\n```", text, re.DOTALL)
    assert match, f"no ```python block after {marker} in README.md"
    return match.group(1)


def test_readme_block_is_found_and_short() -> None:
    code = readme_block()
    assert "import delta_sim" in code and len(code.splitlines()) <= 12


@pytest.fixture(scope="module")
def ran(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    here = tmp_path_factory.mktemp("readme")
    shutil.copytree(ROOT / "scenarios", here / "scenarios")
    proc = subprocess.run(
        [sys.executable, "-c", readme_block()],
        cwd=here,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    return here, proc.stdout


def test_readme_example_prints_the_iae_it_writes(ran) -> None:
    here, out = ran
    document = json.loads((here / "runs" / "python" / "disturbance.metrics.json").read_text())
    assert document["scenario"]["duration"] == 2.0
    # its own folder: never the main job's runs/disturbance.rrd
    assert sorted(p.name for p in (here / "runs").iterdir()) == ["python"]
    rows = {}
    for line in out.splitlines():
        m = re.fullmatch(r"(\w+) \[([-\d.e, ]+)\] ([-\d.e]+)", line)
        if m:
            rows[m.group(1)] = ([float(x) for x in m.group(2).split(",")], float(m.group(3)))
    assert list(rows) == ["pd", "pid", "fuzzy_pd", "fuzzy_pid"]
    contents = read_recording(here / "runs" / "python" / "disturbance.rrd")
    for stored in document["runs"]:
        name = stored["controller"]
        iae, total = rows[name]
        assert iae == [round(x, 4) for x in stored["iae_rad"]]
        assert total == round(stored["iae_total_rad"], 4)
        assert metrics_of(contents.runs[name]).to_dict() == stored
    # Table IV's ordering under the disturbance (from t = 1.15 s): PD > PID > Fuzzy-PD > Fuzzy-PID
    totals = [rows[n][1] for n in ("pd", "pid", "fuzzy_pd", "fuzzy_pid")]
    assert totals == sorted(totals, reverse=True) and len(set(totals)) == 4


def test_readme_example_reports_and_plots(ran) -> None:
    here, out = ran
    (line,) = [x for x in out.splitlines() if x.startswith("max |e| fuzzy_pid:")]
    contents = read_recording(here / "runs" / "python" / "disturbance.rrd")
    run = contents.runs["fuzzy_pid"]
    assert float(line.split()[3]) == abs(run.q_d - run.q).max()
    figures = sorted(p.name for p in (here / "runs" / "python" / "figures").iterdir())
    assert figures == ["fig8.png", "iae.png"]


def test_readme_dataframe_example_builds_the_frame_from_the_recording(ran, monkeypatch) -> None:
    """The README's pandas example, run against the recording the Python block wrote, with a
    stand-in pandas (not a dependency) that keeps the columns it was given."""
    import types

    here, _ = ran
    code = readme_block("<!-- readme:dataframe -->").replace(
        "runs/disturbance.rrd", str(here / "runs" / "python" / "disturbance.rrd")
    )
    fake = types.ModuleType("pandas")
    fake.DataFrame = lambda columns: columns  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "pandas", fake)
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    run = read_recording(here / "runs" / "python" / "disturbance.rrd").runs["pid"]
    frame = scope["frame"]
    assert list(frame) == ["t", "e1", "e2", "e3"]
    assert (frame["t"] == run.t).all() and (frame["e2"] == run.q_d[:, 1] - run.q[:, 1]).all()
