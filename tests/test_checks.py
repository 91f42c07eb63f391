"""delta_sim.experiment.checks branch by branch: each problem a reference or a plant can have is
reported with the message, the instant and the point a user needs.

The checks take any Checkable, so these tests hand them a stand-in: the nominal scenario with
its reference (or another field) replaced by one built to fail at a known instant. Expected
messages are written out here; where a part of one comes from another library (MuJoCo's
compiler, the IK's reason), that library is asked directly.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest
from numpy.typing import ArrayLike

from delta_sim.experiment import checks
from delta_sim.experiment.checks import plant_problem, reference_problem
from delta_sim.experiment.scenario import load_scenario
from delta_sim.experiment.schema import InitialSection
from delta_sim.model import kinematics
from delta_sim.model.params import PAPER_PARAMS, Masses, RobotParams
from delta_sim.model.trajectory import CartesianMotion, Hold, Trajectory
from delta_sim.plant.mjcf import PlantSpec, robot_xml

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = load_scenario(ROOT / "scenarios" / "nominal.yaml")
T_BAD = 0.010  # s: a control instant (1 kHz) whose text differs between .3f and .6g
FAR = (0.0, 0.0, -0.6)  # m: below the reach of every limb


class Stand:
    """The nominal scenario with some of what the checks read replaced."""

    def __init__(self, trajectory: Trajectory | None = None, **overrides: Any) -> None:
        self._trajectory = trajectory
        self._overrides = overrides

    def __getattr__(self, name: str) -> Any:
        if name in self._overrides:
            return self._overrides[name]
        return getattr(NOMINAL, name)

    def reference(self) -> Trajectory:
        return self._trajectory or NOMINAL.reference()


class Spoiled:
    """The nominal reference with one of p, pdot, pddot set to value from t_bad (s) on, and
    until t_end (s) if given."""

    def __init__(
        self, field: str, value: ArrayLike, t_bad: float = T_BAD, t_end: float = np.inf
    ) -> None:
        self.field, self.value, self.t_bad, self.t_end = field, value, t_bad, t_end

    def __call__(self, t: ArrayLike) -> CartesianMotion:
        motion = NOMINAL.reference()(t)
        parts = {k: np.array(getattr(motion, k), dtype=float) for k in ("p", "pdot", "pddot")}
        late = (np.asarray(t) >= self.t_bad - 1e-9) & (np.asarray(t) < self.t_end)
        parts[self.field][late] = self.value
        return CartesianMotion(**parts)


def test_the_stand_in_scenario_passes_the_checks() -> None:
    # Without this every rejection below could come from the stand-in itself.
    assert NOMINAL.hold_compensation and NOMINAL.control_rate == 1000.0
    assert reference_problem(Stand()) is None
    assert plant_problem(Stand()) is None


def test_a_non_finite_reference_is_reported_at_its_first_bad_instant() -> None:
    message = reference_problem(Stand(Spoiled("p", np.nan)))
    assert message == "the reference is not finite at t = 0.010 s"


@pytest.mark.parametrize(("t_bad", "shown"), [(1.0, "1.000"), (2.5, "2.500"), (3.999, "3.999")])
def test_control_instants_are_shown_as_millisecond_steps(t_bad: float, shown: str) -> None:
    message = reference_problem(Stand(Spoiled("p", np.nan, t_bad=t_bad)))
    assert message == f"the reference is not finite at t = {shown} s"


def test_a_half_period_point_is_written_in_full_and_named_as_such() -> None:
    message = reference_problem(Stand(Spoiled("p", np.nan, t_bad=0.0105)))
    assert message == (
        "the reference is not finite at t = 0.0105 s (a half-period point, used by hold "
        "compensation)"
    )


@pytest.mark.parametrize("field", ["pdot", "pddot"])
def test_a_reference_without_finite_motion_is_reported_at_its_first_bad_instant(
    field: str,
) -> None:
    message = reference_problem(Stand(Spoiled(field, np.inf)))
    assert message == "the reference has no finite velocity or acceleration at t = 0.010 s"


def test_a_reference_that_leaves_the_workspace_gives_the_instant_point_and_reason() -> None:
    with pytest.raises(kinematics.UnreachableError) as info:
        kinematics.actuated_angles(np.array(FAR), PAPER_PARAMS.geometry, "out")
    reason = str(info.value).split(": p = ")[0]  # the IK's reason, without its own point
    assert reason and "p =" not in reason and "limb 1" not in reason
    message = reference_problem(Stand(Spoiled("p", FAR)))
    assert message == (
        f"the reference leaves the workspace at t = 0.010 s, p = (0.0000, 0.0000, -0.6000) m: "
        f"{reason}"
    )


def _near_singular_in_one_branch_only() -> tuple[np.ndarray, float, float]:
    """A point (m) away from singularities in the out branch and near one in the in branch,
    with both measures, found by sampling the workspace."""
    g = PAPER_PARAMS.geometry
    rng = np.random.default_rng(0)
    for p in rng.uniform([-0.15, -0.15, -0.4], [0.15, 0.15, -0.1], size=(20000, 3)):
        try:
            measures = [
                kinematics.singularity(kinematics.actuated_angles(p, g, b), p, g)
                for b in ("out", "in")
            ]
        except kinematics.UnreachableError:
            continue
        out, in_ = (min(s.inverse, s.direct) for s in measures)
        if out > 0.3 and in_ < 0.02:
            return p, float(out), float(in_)
    raise AssertionError("no such point in the sample")


def test_the_singularity_check_follows_the_scenarios_branch() -> None:
    p, out, in_ = _near_singular_in_one_branch_only()
    hold = Hold(tuple(p))
    assert reference_problem(Stand(hold, branch="out")) is None, (out, in_)
    message = reference_problem(Stand(hold, branch="in"))
    assert message is not None and "singularity at t = 0.000 s" in message, message
    assert f"(measure {in_:.3g} < singularity_margin" in message


def test_a_joint_offset_without_assembly_is_named_with_its_value() -> None:
    initial = InitialSection(joint_offset=(2.5, 0.0, 0.0))
    message = reference_problem(Stand(initial=initial))
    assert message is not None
    assert message.startswith("initial.joint_offset [2.5, 0.0, 0.0] rad has no assembly: "), message


def test_an_initial_point_off_the_workspace_is_named_as_the_initial_point() -> None:
    offset = (0.0, 0.0, -0.3)
    p0 = NOMINAL.reference()(0.0).p + np.array(offset)
    message = reference_problem(Stand(initial=InitialSection(offset=offset)))
    shown = ", ".join(f"{v:.4f}" for v in p0)
    assert message is not None
    assert message.startswith(
        f"the initial point leaves the workspace at t = 0.000 s, p = ({shown}) m: unreachable"
    ), message


def test_a_joint_offset_on_a_reference_unreachable_at_the_start_reports_the_reference() -> None:
    # Unreachable for the first 0.5 s only: the check must look at the reference at t = 0.
    initial = InitialSection(joint_offset=(2.5, 0.0, 0.0))
    message = reference_problem(Stand(Spoiled("p", FAR, t_bad=0.0, t_end=0.5), initial=initial))
    assert message is not None
    assert message.startswith(
        "the reference leaves the workspace at t = 0.000 s, p = (0.0000, 0.0000, -0.6000) m: "
    ), message


def test_a_plant_mujoco_cannot_build_is_reported_with_mujocos_first_line() -> None:
    masses = Masses(m_p=0.4, m_a=0.0, m_b=0.0, g=9.81)
    spec = PlantSpec(
        fidelity="ideal", params=RobotParams(geometry=PAPER_PARAMS.geometry, masses=masses)
    )
    with pytest.raises(ValueError) as info:
        mujoco.MjModel.from_xml_string(robot_xml(spec))
    first = str(info.value).strip().splitlines()[0].removeprefix("Error: ")
    assert first and not first.startswith("Error")
    assert plant_problem(Stand(plant_spec=lambda: spec)) == (
        "plant: MuJoCo cannot build or assemble the robot from these parameters "
        f"(geometry, masses, payload): {first}"
    )


def test_a_plant_failure_without_a_message_is_named_by_its_type(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def fails(spec: PlantSpec) -> None:
        raise ArithmeticError()

    monkeypatch.setattr(checks, "Plant", fails)
    assert plant_problem(Stand()) == (
        "plant: MuJoCo cannot build or assemble the robot from these parameters "
        "(geometry, masses, payload): ArithmeticError"
    )


def test_the_plant_check_needs_only_one_controller() -> None:
    assert plant_problem(Stand(controllers=NOMINAL.controllers[:1])) is None
