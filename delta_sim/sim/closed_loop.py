"""The closed loop: many runs, each a controller driving its plant along a reference, stepped
together; every signal buffered. A single run is a batch of one (simulate wraps simulate_batch).

Data flows one way. Up front, for every run: the reference at all control instants (closed
form, vectorised, shared by the runs with the same reference and timing), the hold
corrections, and the initial state (initial.initial_state, the one place it is decided). Then
each control step, for all live runs of a group at once: read the plant state from the
mujoco.batch.Batch views, add each run's own seeded sensor noise, ask the controllers for
torques (ComputedTorque rows in one vectorised call, any other Controller per run), apply
faults, set the disturbances of each physics substep from each run's precomputed timeline,
step the batch on its thread pool, write the step into preallocated (runs, steps, ...) arrays,
and check every run for divergence. A diverged run is frozen (no longer stepped), its partial
result kept and marked; the others go on. Every signal at index k is the value AT t_k = k T:
q, qdot before the step, qddot the plant's acceleration at that state under the torque and
disturbance applied from t_k, the disturbance at t_k.

A run's numbers do not depend on which runs share its batch or on the thread count: MuJoCo's
batch is bit-identical to one MjData per run, each run draws its noise from its own generator,
and the controller arithmetic of a row does not depend on the other rows.

This module holds the entry points: simulate (one run) and simulate_batch (many; jobs grouped
by MuJoCo layout, integrator, timestep and control period, one group after another). The rest
is beside it, in the order of the data flow: config (RunConfig, RunJob: what to run),
group_state (everything decided up front), control_step (each control step, from sensing to
recording, and its check), plant_step (the physics of the period), group (the loop over the
steps) and result (RunResult, what comes back).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Hashable, Sequence

from delta_sim.control.computed_torque import Controller
from delta_sim.model.trajectory import Trajectory
from delta_sim.plant.plant import Plant, PlantSpec
from delta_sim.sim.config import RunConfig, RunJob, payload_problem, physics_substeps
from delta_sim.sim.group import Group
from delta_sim.sim.result import RunResult

__all__ = ["simulate", "simulate_batch"]


def simulate(
    plant: Plant,
    controller: Controller,
    trajectory: Trajectory,
    config: RunConfig,
    name: str | None = None,
    progress: Callable[[int], None] | None = None,
) -> RunResult:
    """Run one controller on the plant along the trajectory; never raises on divergence.

    A batch of one on plant's model (the same loop as simulate_batch); afterwards plant.data
    holds the run's final state. progress, if given, is called with the number of control
    steps done, every 100 steps.
    """
    job = RunJob(plant.spec, controller, trajectory, config, name or controller.kind)
    (result,) = _simulate([job], [plant], nthread=1, progress=progress, keep=plant)
    return result


def simulate_batch(
    jobs: Sequence[RunJob],
    nthread: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[RunResult]:
    """Simulate every job; results in the order of jobs, each equal to the job run alone.

    Jobs whose plants have the same MuJoCo layout, integrator, timestep and control period are
    stepped together as one mujoco.batch.Batch (a model per distinct PlantSpec); the groups run
    one after another. progress, if given, is called with the total number of control steps
    done so far. nthread: threads for the physics (None: one per core this process may run
    on, at most one per run of a group); results are the same for any thread count. On a
    machine whose cores are busy with other work, nthread=1 can be faster: the pool's
    threads then wait for a core at every step (measured: a 2-thread batch of 4 runs at
    1.9x the speed of a 1-thread one on an idle 2-core machine, 0.6x beside one busy
    process).
    """
    plants: dict[PlantSpec, Plant] = {}
    for job in jobs:
        if job.plant not in plants:
            plants[job.plant] = Plant(job.plant)
    return _simulate(jobs, [plants[j.plant] for j in jobs], nthread, progress)


def _simulate(
    jobs: Sequence[RunJob],
    plants: Sequence[Plant],
    nthread: int | None,
    progress: Callable[[int], None] | None,
    keep: Plant | None = None,
) -> list[RunResult]:
    groups: dict[Hashable, list[int]] = {}
    for i, (job, plant) in enumerate(zip(jobs, plants, strict=True)):
        m = plant.model
        dt = float(m.opt.timestep)
        n_sub = physics_substeps(job.config.control_period, dt)
        if bad := payload_problem(plant.platform_mass, job.config.payload_changes):
            raise ValueError(f"{job.name}: payload change {bad[0]}: {bad[1]}")
        layout = (
            m.nq, m.nv, m.nu, m.na, m.nbody, m.njnt, m.ngeom, m.nsite, m.neq, m.nsensordata,
            m.nhistory,
        )  # fmt: skip
        key = (layout, int(m.opt.integrator), dt, n_sub, job.config.control_period)
        groups.setdefault(key, []).append(i)
    results: list[RunResult | None] = [None] * len(jobs)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    done = 0
    for members in groups.values():
        wanted = min(cores or 1, len(members)) if nthread is None else int(nthread)
        threads = max(1, wanted)
        group = Group([jobs[i] for i in members], [plants[i] for i in members], threads)

        def report(k: int, base: int = done) -> None:
            if progress is not None:
                progress(base + k)

        for i, result in zip(members, group.run(report), strict=True):
            results[i] = result
        done += group.total_steps
        if keep is not None:
            group.batch.get_data(0, keep.data)
    if progress is not None:
        progress(done)
    return [r for r in results if r is not None]
