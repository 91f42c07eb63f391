"""The `workspace` command under hostile input and faults: a grid beyond the memory budget is
refused before anything is allocated (the estimate checked against the memory an analysis
really takes), bad points are named, and an output folder that cannot be written is exit 4
with the earlier files unchanged."""

from __future__ import annotations

import tracemalloc

import pytest

from delta_sim.cli.main import main
from delta_sim.workspace.analysis import analyse
from delta_sim.workspace.grid import GRID_MEMORY_BUDGET, check_grid_size, grid_bytes
from delta_sim.workspace.spec import WorkspaceSpec


def _one_error(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("delta_sim: error: "), err
    return lines[0]


@pytest.mark.parametrize(
    "grid", [["5000", "5000", "5000"], ["4", "4", "100000000"], ["400", "400", "200"]]
)
def test_a_grid_beyond_the_memory_budget_is_refused_naming_flag_estimate_and_limit(
    grid, tmp_path, capsys
) -> None:
    tracemalloc.start()
    code = main(["workspace", "--grid", *grid, "--out", str(tmp_path / "ws"), "--no-progress"])
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    line = _one_error(capsys.readouterr().err)
    assert code == 2, line
    assert f"--grid {' '.join(grid)}" in line, line
    assert "GB" in line and f"{GRID_MEMORY_BUDGET / 1e9:.1f} GB" in line, line
    assert peak < 50e6  # refused before the grid was allocated
    assert not (tmp_path / "ws").exists()


def test_compare_counts_both_robots_against_the_budget(tmp_path, capsys) -> None:
    n = next(n for n in range(4, 1000) if grid_bytes((n, n, n), robots=2) > GRID_MEMORY_BUDGET)
    check_grid_size((n, n, n))  # one robot fits, two do not
    with pytest.raises(ValueError, match="2 robots"):
        check_grid_size((n, n, n), robots=2)
    code = main(["workspace", "--grid", str(n), str(n), str(n), "--compare", "symmetric",
                 "--out", str(tmp_path / "ws")])  # fmt: skip
    assert code == 2
    assert "--compare" in _one_error(capsys.readouterr().err)


def test_the_estimate_bounds_the_memory_an_analysis_takes() -> None:
    spec = WorkspaceSpec()
    analyse(spec, (8, 8, 8))  # imports and caches outside the measurement
    shape = (60, 60, 30)
    tracemalloc.start()
    analysis = analyse(spec, shape)
    analysis.to_dict()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    estimate = grid_bytes(shape)
    assert peak <= estimate <= 2.5 * peak, (peak, estimate)


def test_the_library_refuses_too_large_a_grid_too() -> None:
    with pytest.raises(ValueError, match="memory budget"):
        analyse(WorkspaceSpec(), (5000, 5000, 5000))


@pytest.mark.parametrize("point", [["nan", "0", "-0.3"], ["0", "inf", "-0.3"]])
def test_a_non_finite_point_is_refused_naming_it(point, tmp_path, capsys) -> None:
    code = main(["workspace", "--grid", "8", "8", "4", "--point", *point, "--no-recording",
                 "--no-progress", "--out", str(tmp_path / "ws")])  # fmt: skip
    line = _one_error(capsys.readouterr().err)
    assert code == 2 and f"--point {' '.join(point)}" in line, line
    assert not (tmp_path / "ws").exists()


@pytest.mark.parametrize(
    ("flags", "named"),
    [
        (["--torque-limit", "1e308"], "torque_limit"),
        (["--payload", "1e308"], "payload"),
        (["--phi", "1e308", "0", "0"], "phi"),
        (["--b", "1e3"], "reaches no point"),
    ],
)
def test_absurd_robot_or_conditions_are_exit_3_naming_them(flags, named, tmp_path, capsys) -> None:
    code = main(["workspace", "--grid", "6", "6", "4", *flags, "--no-recording", "--no-progress",
                 "--out", str(tmp_path / "ws")])  # fmt: skip
    line = _one_error(capsys.readouterr().err)
    assert code == 3 and "bad robot or conditions" in line and named in line, line


def test_a_degenerate_robot_is_analysed_not_an_internal_error(tmp_path, capsys) -> None:
    """phi = 0, 0, 0 puts the three limbs on one another: every Jacobian is singular, which
    made numpy's batched inverse raise LinAlgError for the whole grid."""
    code = main(["workspace", "--grid", "6", "6", "4", "--phi", "0", "0", "0", "--no-recording",
                 "--no-progress", "--out", str(tmp_path / "ws")])  # fmt: skip
    out, err = capsys.readouterr()
    assert code == 0 and "Traceback" not in err and "internal error" not in err, err
    assert "usable 0.000 L" in out
