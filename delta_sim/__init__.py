"""delta_sim: a MuJoCo testbed for the asymmetric 3-RRPaR Delta-family parallel robot.

Subpackages, in the order data flows (docs/architecture.md): model (the paper's analytic robot,
Sections II-III), plant (the MuJoCo "real" robot), control (Section IV: computed torque and the
fuzzy supervisors), sim (the batched closed loop and its metrics), recording (Rerun files and
figures), experiment (scenario files to results on disk), study (many runs), paper (Table IV
analysed), workspace, cli; compiled (numba kernels) and runtime (atomic files, interrupts) at
the bottom.

The public API is re-exported here (``__all__``). Importing the package is cheap: each name
is imported from its module on first use (PEP 562), so ``import delta_sim`` does not load
MuJoCo, numba, Rerun or matplotlib until a name that needs them is touched.

Examples
--------
>>> import delta_sim
>>> scenario = delta_sim.load_scenario("scenarios/nominal.yaml").replace(duration=0.05)
>>> results = delta_sim.run(scenario)
>>> sorted(m.controller for m in results.metrics)
['fuzzy_pd', 'fuzzy_pid', 'pd', 'pid']
"""

from __future__ import annotations

import importlib
import sys as _sys
from typing import TYPE_CHECKING, Any

if _sys.argv[:1] == ["-m"]:
    # `python -m delta_sim`: runpy imports this package before __main__, and with it numpy
    # and whatever the package re-exports; handle interrupts from the first instant.
    from delta_sim.runtime import interrupts as _interrupts

    _interrupts.install()

from delta_sim.model.params import PAPER_PARAMS, Geometry, Masses, RobotParams

if TYPE_CHECKING:  # what the type checker sees; _LAZY says where each name lives at run time
    from delta_sim.control.computed_torque import (
        ComputedTorque,
        Controller,
        ControlOutput,
        FuzzySupervisor,
        GainBounds,
        Gains,
        SupervisorScaling,
    )
    from delta_sim.experiment.runner import OutputError, ScenarioResults, run, write_results
    from delta_sim.experiment.scenario import Scenario, ScenarioError, load_scenario, parse_scenario
    from delta_sim.model.kinematics import JointMotion
    from delta_sim.model.pick_place import MotionLimits, PickPlace
    from delta_sim.model.trajectory import (
        Hold,
        QuinticMove,
        Sinusoid,
        Trajectory,
        joint_reference,
        paper_eq37,
    )
    from delta_sim.plant.disturbance import Disturbance, Profile
    from delta_sim.plant.plant import Plant, PlantSpec
    from delta_sim.recording import (
        RecordingContents,
        RecordingError,
        read_recording,
        write_recording,
    )
    from delta_sim.recording.figures import plot_recording, render_recording
    from delta_sim.sim.metrics import RunMetrics, metrics_of
    from delta_sim.sim.result import RunResult
    from delta_sim.study.cycle_time import fastest_cycle

_LAZY: dict[str, str] = {
    # scenario files -> run -> results
    "Scenario": "delta_sim.experiment.scenario",
    "ScenarioError": "delta_sim.experiment.scenario",
    "load_scenario": "delta_sim.experiment.scenario",
    "parse_scenario": "delta_sim.experiment.scenario",
    "run": "delta_sim.experiment.runner",
    "write_results": "delta_sim.experiment.runner",
    "ScenarioResults": "delta_sim.experiment.runner",
    "OutputError": "delta_sim.experiment.runner",
    "RunResult": "delta_sim.sim.result",
    # the plant
    "Plant": "delta_sim.plant.plant",
    "PlantSpec": "delta_sim.plant.plant",
    # controllers
    "Controller": "delta_sim.control.computed_torque",
    "ControlOutput": "delta_sim.control.computed_torque",
    "ComputedTorque": "delta_sim.control.computed_torque",
    "Gains": "delta_sim.control.computed_torque",
    "FuzzySupervisor": "delta_sim.control.computed_torque",
    "GainBounds": "delta_sim.control.computed_torque",
    "SupervisorScaling": "delta_sim.control.computed_torque",
    "JointMotion": "delta_sim.model.kinematics",
    # references and disturbances
    "Trajectory": "delta_sim.model.trajectory",
    "Sinusoid": "delta_sim.model.trajectory",
    "QuinticMove": "delta_sim.model.trajectory",
    "Hold": "delta_sim.model.trajectory",
    "paper_eq37": "delta_sim.model.trajectory",
    "joint_reference": "delta_sim.model.trajectory",
    "PickPlace": "delta_sim.model.pick_place",
    "MotionLimits": "delta_sim.model.pick_place",
    "fastest_cycle": "delta_sim.study.cycle_time",
    "Disturbance": "delta_sim.plant.disturbance",
    "Profile": "delta_sim.plant.disturbance",
    # metrics, recordings, figures
    "metrics_of": "delta_sim.sim.metrics",
    "RunMetrics": "delta_sim.sim.metrics",
    "read_recording": "delta_sim.recording",
    "write_recording": "delta_sim.recording",
    "RecordingContents": "delta_sim.recording",
    "RecordingError": "delta_sim.recording",
    "plot_recording": "delta_sim.recording.figures",
    "render_recording": "delta_sim.recording.figures",
}

__all__ = [
    "PAPER_PARAMS",
    "ComputedTorque",
    "ControlOutput",
    "Controller",
    "Disturbance",
    "FuzzySupervisor",
    "GainBounds",
    "Gains",
    "Geometry",
    "Hold",
    "JointMotion",
    "Masses",
    "MotionLimits",
    "OutputError",
    "PickPlace",
    "Plant",
    "PlantSpec",
    "Profile",
    "QuinticMove",
    "RecordingContents",
    "RecordingError",
    "RobotParams",
    "RunMetrics",
    "RunResult",
    "Scenario",
    "ScenarioError",
    "ScenarioResults",
    "Sinusoid",
    "SupervisorScaling",
    "Trajectory",
    "__version__",
    "fastest_cycle",
    "joint_reference",
    "load_scenario",
    "metrics_of",
    "paper_eq37",
    "parse_scenario",
    "plot_recording",
    "read_recording",
    "render_recording",
    "run",
    "write_recording",
    "write_results",
]

__version__ = "0.1.0"


def __getattr__(name: str) -> Any:
    """Import a public name from its module on first use, then keep it here."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'delta_sim' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
