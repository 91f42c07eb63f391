"""Prints the figures quoted in docs/model.md and models/delta_3rrpar/README.md.

    python benchmarks/model_fidelity.py

Analytic model vs MuJoCo plant over a seeded workspace sample (both branches), open-loop replay
of Eq. 37, loop-closure error over 60 s, and the Fig. 7(d) torque range.
"""

from __future__ import annotations

import numpy as np

from delta_sim import PAPER_PARAMS
from delta_sim.model import dynamics, kinematics, trajectory
from delta_sim.plant.plant import Plant, PlantSpec


def main() -> None:
    params = PAPER_PARAMS
    points = kinematics.sample_workspace(params.geometry, 400, seed=1)
    for fidelity in ("ideal", "realistic"):
        plant = Plant(PlantSpec(fidelity=fidelity))
        err_m, err_g, gap, closure = [], [], [], []
        for branch in ("out", "in"):
            for p in points:
                plant.reset(p, branch=branch)
                closure.append(plant.loop_closure_error())
                eff = plant.effective_dynamics()
                mass, grav = (
                    dynamics.mass_matrix(plant.q, params),
                    dynamics.gravity(plant.q, params),
                )
                err_m.append(np.max(np.abs(eff.M - mass)) / np.max(np.abs(mass)))
                err_g.append(np.max(np.abs(eff.G - grav)) / np.max(np.abs(grav)))
                gap.append(1 - np.trace(eff.M) / np.trace(mass))
        print(
            f"{fidelity:9s} {len(err_m)} configs: max |M_eff - M|/max|M| = {max(err_m):.2e}, "
            f"max |G_eff - G|/max|G| = {max(err_g):.2e}, trace gap 1 - tr(M_eff)/tr(M) in "
            f"[{min(gap):.4f}, {max(gap):.4f}], loop closure after reset <= {max(closure):.1e} m"
        )

    traj = trajectory.paper_eq37()
    plant = Plant(PlantSpec(fidelity="ideal"))
    start = traj(0.0)
    plant.reset(start.p, start.pdot)
    dt, worst, worst_closure = plant.model.opt.timestep, 0.0, 0.0
    for k in range(300):
        ref = trajectory.joint_reference(traj, (k + 0.5) * dt, params.geometry)
        plant.step(dynamics.inverse_dynamics(ref.q, ref.qdot, ref.qddot, params))
        worst = max(worst, float(np.linalg.norm(plant.platform_position - traj(plant.time).p)))
        worst_closure = max(worst_closure, plant.loop_closure_error())
    print(
        f"open-loop replay of Eq. 37, ideal plant, 0.3 s: max path error {worst * 1e6:.3f} um, "
        f"max loop closure {worst_closure:.1e} m"
    )

    plant = Plant(PlantSpec(fidelity="realistic", damping=0.01))
    q_home, hold = plant.q, dynamics.gravity(plant.q, params)
    worst_closure = 0.0
    for k in range(60_000):
        tau = hold + 20.0 * (q_home - plant.q) - 1.0 * plant.qdot + 0.5 * np.sin(2e-3 * np.pi * k)
        plant.step(tau)
        worst_closure = max(worst_closure, plant.loop_closure_error())
    print(
        f"60 s joint PD + 0.5 N.m sinusoid, realistic plant: max loop closure {worst_closure:.1e} m"
    )

    t = np.linspace(0.0, 4.0, 4001)
    tau = dynamics.trajectory_torques(traj, t, params)
    for i in range(3):
        print(
            f"Fig. 7(d) joint {i + 1}: tau in [{tau[:, i].min():+.3f}, {tau[:, i].max():+.3f}] N.m"
        )


if __name__ == "__main__":
    main()
