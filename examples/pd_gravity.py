"""A controller of your own in the delta_sim loop: PD plus gravity compensation.

    tau = K_P (q_d - q) + K_D (qdot_d - qdot) + G-hat(q)

with torque-level gains (K_P in N.m/rad, K_D in N.m s/rad, one per joint) and G-hat the
gravity torque of the analytic model (delta_sim.model.dynamics.gravity, Eqs. 16, 17, 26) at the
measured joint angles. Unlike computed torque (Eq. 28) it uses no inertia model: it holds a
point exactly (at rest the plant's gravity is cancelled, so a constant joint torque d is met
by the spring alone, e = q_d - q = -d / K_P per joint) but lags a moving reference.

It uses only the public plug-in interface (delta_sim.Controller: kind, reset(), a call per
control step returning a delta_sim.ControlOutput), so it runs under a scenario's conditions,
goes into the recording and the metrics, and `python -m delta_sim inspect` / `plot` read it
like a built-in run. As a script it runs beside the scenario's own controllers:

    python examples/pd_gravity.py --out runs   # writes runs/disturbance_pd_gravity.rrd
    python examples/pd_gravity.py SCENARIO.yaml --out DIR --duration 1 --kp 60 --kd 4
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import delta_sim
from delta_sim.model import dynamics

ROOT = Path(__file__).resolve().parent.parent


def _per_joint(value: float | tuple[float, float, float], name: str) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    if not (np.all(np.isfinite(arr)) and np.all(arr >= 0)):
        raise ValueError(f"{name} must be non-negative (one number or one per joint), got {value}")
    return arr


@dataclass
class PDGravity:
    """PD plus gravity compensation (see the module docstring); a delta_sim.Controller.

    model: the robot parameters G-hat comes from (e.g. Scenario.model_params(): the
    controller's own, possibly wrong, model); kp (N.m/rad) and kd (N.m s/rad): one number or
    one per joint. It keeps no state, so reset() has nothing to clear.
    """

    model: delta_sim.RobotParams
    kp: float | tuple[float, float, float] = 50.0
    kd: float | tuple[float, float, float] = 3.0
    _kp: np.ndarray = field(init=False, repr=False)
    _kd: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._kp = _per_joint(self.kp, "kp")
        self._kd = _per_joint(self.kd, "kd")

    @property
    def kind(self) -> str:
        return "pd_gravity"

    def reset(self) -> None:
        pass

    def __call__(
        self, q: np.ndarray, qdot: np.ndarray, ref: delta_sim.JointMotion, dt: float
    ) -> delta_sim.ControlOutput:
        e = ref.q - q
        edot = ref.qdot - qdot
        g_hat = dynamics.gravity(q, self.model)
        tau = self._kp * e + self._kd * edot + g_hat
        return delta_sim.ControlOutput(tau=tau, e=e, edot=edot, signals={"g_hat": g_hat})


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "scenario", nargs="?", type=Path, default=ROOT / "scenarios" / "disturbance.yaml"
    )
    parser.add_argument("--out", type=Path, default=Path("runs"), help="output folder")
    parser.add_argument("--duration", type=float, help="override the scenario's duration (s)")
    parser.add_argument("--kp", type=float, default=50.0, help="K_P of every joint (N.m/rad)")
    parser.add_argument("--kd", type=float, default=3.0, help="K_D of every joint (N.m s/rad)")
    parser.add_argument(
        "--alone", action="store_true", help="run only PD+G, not the scenario's controllers"
    )
    args = parser.parse_args(argv)

    scenario = delta_sim.load_scenario(args.scenario)
    # Its own file names (runs/<scenario>_pd_gravity.rrd): never the scenario's own results.
    scenario = scenario.replace(name=f"{scenario.name}_pd_gravity")
    if args.duration is not None:
        scenario = scenario.replace(duration=args.duration)
    controller = PDGravity(scenario.model_params(), kp=args.kp, kd=args.kd)
    results = delta_sim.run(
        scenario, controllers={"pd_gravity": controller}, scenario_controllers=not args.alone
    )
    rrd, metrics_file = delta_sim.write_results(results, args.out, str(args.scenario))
    print(f"{'run':<12} {'IAE j1':>8} {'j2':>8} {'j3':>8} {'sum':>8}  (rad s)  status")
    for m in results.metrics:
        iae = " ".join(f"{x:8.4f}" for x in m.iae_rad)
        print(f"{m.controller:<12} {iae} {m.iae_total_rad:8.4f}           {m.status}")
    print(f"wrote {rrd} and {metrics_file}")
    return 0 if results.complete else 1


if __name__ == "__main__":
    raise SystemExit(main())
