"""The identification experiment on a scenario's plant: excitation, closed-loop run, estimation,
validation, truth, and the files it writes.

The scenario gives the plant, its sensing and its actuation; its trajectory and controllers are
replaced by the excitation (delta_sim.identification.excitation) and a stiff PD on the reference
(IdentificationPD, what labs use), and a second Fourier trajectory of another period and seed
for validation. Both runs are one batch (closed_loop.simulate_batch), with the scenario's run
conditions (sensing, delays, torque noise; no disturbance). The identification reads what a lab
reads: the measured positions (q_meas, the encoders; q where sensing is ideal) and the
COMMANDED torque tau (what the drive is told; the torque noise and the motor's dynamics are
what the model does not know), processed by estimation.process. Reference-based instruments
give the IV estimate.

identify -> Identification; write_identification writes DIR/identified.yaml, DIR/torques.png
(measured against predicted torque per joint on the validation run) and DIR/identification.rrd
(both runs, through the scenario recording writer).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from delta_sim._types import Array
from delta_sim.control.computed_torque import ControlOutput
from delta_sim.experiment.scenario import Scenario
from delta_sim.identification import base as base_module
from delta_sim.identification import estimation, excitation, truth
from delta_sim.identification.excitation import FourierExcitation
from delta_sim.model import regressor
from delta_sim.model.kinematics import JointMotion
from delta_sim.model.params import RobotParams
from delta_sim.runtime.atomic import write_bytes_atomic
from delta_sim.sim.closed_loop import simulate_batch
from delta_sim.sim.config import RunJob
from delta_sim.sim.initial import InitialCondition
from delta_sim.sim.result import RunResult

__all__ = [
    "Identification",
    "IdentificationError",
    "IdentificationPD",
    "document",
    "identify",
    "write_identification",
]


class IdentificationError(ValueError):
    """An identification that cannot be run: a bad excitation (its first bad time) or data
    that do not excite every base parameter."""


@dataclass
class IdentificationPD:
    """tau = kp (q_d - q) + kd (qdot_d - qdot): a stiff PD on the reference, no model.

    kp (N.m/rad) and kd (N.m s/rad): with the joints' effective inertia of about 0.04 kg m^2 a
    50 rad/s, well-damped loop; kd = 40 (a 1000 rad/s derivative bandwidth) chattered under the
    industrial drives' 1 ms command delay (torque RMS 5 N.m instead of 1) and ruined the data."""

    kp: float = 100.0
    kd: float = 6.0
    kind: str = "identification_pd"

    def reset(self) -> None:
        return None

    def __call__(self, q: Array, qdot: Array, ref: JointMotion, dt: float) -> ControlOutput:
        return ControlOutput(tau=self.kp * (ref.q - q) + self.kd * (ref.qdot - qdot))


@dataclass(frozen=True)
class Identification:
    """What identify computed (see write_identification for the file)."""

    base: base_module.BaseParameters
    excitation: FourierExcitation
    validation: FourierExcitation
    condition: float
    estimates: dict[str, estimation.Estimate]
    true_beta: Array
    paper_beta: Array
    validation_rms: dict[str, float]
    validation_torque_rms: float
    runs: list[RunResult]
    measured: Array
    predicted: dict[str, Array]
    t_validation: Array
    rod_deficit: float
    mass_mismatch: tuple[float, float]


def _measured(result: RunResult, shift: int = 0) -> tuple[Array, Array]:
    """(q, tau) as the lab has them: encoder positions, and the commanded torque aligned with
    the instant it acts (shift: the drives' command delay in control periods, which a lab knows
    from its bus cycle); the first shift samples repeat the first command (the robot at rest)."""
    r = result.truncated()
    q = r.q if r.q_meas is None else r.q_meas
    tau = r.tau
    if shift:
        tau = np.concatenate([np.repeat(tau[:1], shift, axis=0), tau[:-shift]])
    return q, tau


def _moving(signals: estimation.ProcessedSignals, min_speed: float) -> NDArray[np.bool_]:
    """Which rows (sample, joint) have the joint moving at min_speed (rad/s) or faster: near
    rest the friction is stiction, whatever holds the joint, which no Coulomb model predicts,
    so those rows are left out (Gautier's practice)."""
    mask: NDArray[np.bool_] = np.abs(signals.qdot).reshape(-1) >= min_speed
    return mask


def _rows(
    signals: estimation.ProcessedSignals, base: base_module.BaseParameters, params: RobotParams
) -> tuple[Array, Array, Array]:
    y = regressor.regressor(
        signals.q, signals.qdot, signals.qddot, params.geometry, params.masses.g
    )
    w = base.columns(y).reshape(-1, base.count)
    joint = np.tile(np.arange(3), len(signals.t)).astype(float)
    return w, signals.tau.reshape(-1), joint


def identify(
    scenario: Scenario,
    seed: int = 0,
    period: float = 2.0,
    periods: int = 3,
    harmonics: int = 5,
    limits: excitation.ExcitationLimits | None = None,
    friction: bool = True,
    cutoff: float = 20.0,
    decimate: int = 5,
    starts: int = 2,
    iterations: int = 400,
    exact: bool = False,
    min_speed: float = 0.05,
    pd: IdentificationPD | None = None,
) -> Identification:
    """Identify the scenario's plant (see the module). friction False leaves the friction
    and offset columns out (the ideal plant has none). exact: use the plant's own q, qdot,
    qddot and torque (an ideal sensor, no processing; the test of the method). Rows of a joint
    slower than min_speed (rad/s) are left out of the fit and the validation (stiction). pd: the
    identification controller (default IdentificationPD())."""
    spec = scenario.plant_spec()
    params = scenario.model_params()  # the prior model: the excitation's torque check uses it
    geometry_params = spec.params
    limits = limits or excitation.ExcitationLimits(
        torque=0.7 * spec.torque_limit, singularity_margin=scenario.singularity_margin
    )
    full = base_module.structural_base(geometry_params.geometry, geometry_params.masses.g)
    keep = [k for k, n in enumerate(full.short_names) if friction or n[:2] in ("ZZ", "MX", "MP")]
    base = _subset(full, keep)
    centre = (0.0, 0.0, -0.29)
    exciting, cond = excitation.optimise_excitation(
        params, base, limits, centre, period, harmonics, seed, starts, iterations,
        branch=scenario.branch,
    )  # fmt: skip
    val, _ = excitation.optimise_excitation(
        params, base, limits, centre, period * 1.3, harmonics, seed + 1, 1, 0,
        branch=scenario.branch,
    )  # fmt: skip
    rate = scenario.control_rate
    for name, trajectory, duration in (("excitation", exciting, period * periods),
                                       ("validation", val, val.period)):  # fmt: skip
        t = np.arange(round(duration * rate) + 1) / rate
        problem = excitation.excitation_problem(trajectory, t, params, limits, scenario.branch)
        if problem is not None:
            raise IdentificationError(f"{name}: {problem}")
    config = dataclasses.replace(
        scenario.run_config(), initial=InitialCondition(kind="rest"), disturbances=(),
        payload_changes=(), actuator_losses=(),
    )  # fmt: skip
    jobs = [
        RunJob(
            spec,
            pd or IdentificationPD(),
            exciting,
            dataclasses.replace(config, duration=period * periods),
            "excitation",
        ),
        RunJob(
            spec,
            pd or IdentificationPD(),
            val,
            dataclasses.replace(config, duration=val.period),
            "validation",
        ),
    ]
    runs = simulate_batch(jobs)
    for run in runs:
        if not run.complete:
            raise IdentificationError(f"the {run.controller} run diverged: {run.message}")
    shift = round(spec.actuation.delay * scenario.control_rate)
    ident = _signals(runs[0], shift, exact, cutoff, decimate)
    w, y, joint = _rows(ident, base, geometry_params)
    moving = _moving(ident, min_speed)
    w, y, joint = w[moving], y[moving], joint[moving]
    r0 = runs[0].truncated()
    at = np.searchsorted(r0.t, ident.t - 1e-9)
    reference = estimation.ProcessedSignals(
        ident.t, r0.q_d[at], r0.qdot_d[at], r0.qddot_d[at], ident.tau
    )
    z, _, _ = _rows(reference, base, geometry_params)
    z = z[moving]
    names = base.short_names
    try:
        estimates = {
            "ols": estimation.ordinary_least_squares(w, y, names),
            "wls": estimation.weighted_least_squares(w, y, joint, names),
            "iv": estimation.instrumental_variables(w, z, y, names),
        }
    except estimation.RankError as exc:
        raise IdentificationError(str(exc)) from None
    valid = _signals(runs[1], shift, exact, cutoff, decimate)
    wv, yv, _ = _rows(valid, base, geometry_params)
    moving_v = _moving(valid, min_speed)
    paper_beta = base.of(regressor.paper_parameters(params))
    predicted = {name: wv @ e.beta for name, e in estimates.items()}
    predicted["paper"] = wv @ paper_beta
    rms = {name: _rms((yv - p)[moving_v]) for name, p in predicted.items()}
    return Identification(
        base=base,
        excitation=exciting,
        validation=val,
        condition=cond,
        estimates=estimates,
        true_beta=base.of(truth.true_parameters(spec)),
        paper_beta=paper_beta,
        validation_rms=rms,
        validation_torque_rms=_rms(yv[moving_v]),
        runs=runs,
        measured=valid.tau,
        predicted={k: v.reshape(-1, 3) for k, v in predicted.items()},
        t_validation=valid.t,
        rod_deficit=truth.rod_inertia_deficit(spec),
        mass_mismatch=truth.mass_matrix_mismatch(spec),
    )


def _signals(
    result: RunResult, shift: int, exact: bool, cutoff: float, decimate: int
) -> estimation.ProcessedSignals:
    """What the estimation reads of a run: the plant's own signals (exact), or the measured
    ones (encoders, commanded torque shifted by the drives' delay) processed as a lab does."""
    if exact:
        return _exact(result, decimate)
    q, tau = _measured(result, shift)
    return estimation.process(result.t[: result.n], q, tau, cutoff, decimate)


def _exact(result: RunResult, decimate: int, trim: float = 0.1) -> estimation.ProcessedSignals:
    """The plant's own signals (no sensor, no processing), decimated, trim s dropped at the start
    (the loop-closure constraints settle under gravity in the first milliseconds)."""
    r = result.truncated()
    keep = np.flatnonzero(r.t >= trim)[::decimate]
    tau = r.tau if r.tau_produced is None else r.tau_produced
    return estimation.ProcessedSignals(r.t[keep], r.q[keep], r.qdot[keep], r.qddot[keep], tau[keep])


def _subset(full: base_module.BaseParameters, keep: list[int]) -> base_module.BaseParameters:
    return base_module.BaseParameters(
        independent=tuple(full.independent[k] for k in keep),
        dependent=full.dependent,
        K=full.K[keep],
        T=full.T[keep],
    )


def _rms(x: Array) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def document(ident: Identification, source: str, method: str = "iv") -> dict[str, Any]:
    """The contents of identified.yaml (plain data)."""
    chosen = ident.estimates[method]
    rows = []
    for k, name in enumerate(ident.base.short_names):
        true = float(ident.true_beta[k])
        row: dict[str, Any] = {
            "name": name,
            "combination": ident.base.names[k],
            "unit": regressor.PARAMETER_UNITS[regressor.PARAMETER_NAMES[ident.base.independent[k]]],
            "true": true,
            "paper": float(ident.paper_beta[k]),
        }
        for m, e in ident.estimates.items():
            row[m] = float(e.beta[k])
            row[f"{m}_std"] = float(e.std[k])
        row["error"] = float(chosen.beta[k]) - true
        row["relative_error"] = (row["error"] / true) if true else None
        rows.append(row)
    return {
        "scenario_file": source,
        "method": method,
        "torque_used": "commanded (tau): what the drive is told",
        "positions_used": "measured (q_meas: the encoders), differentiated after a zero-phase "
        "low-pass",
        "condition_number": ident.condition,
        "base_parameters": rows,
        "base_map": {
            "standard_names": list(regressor.PARAMETER_NAMES),
            "independent": list(ident.base.independent),
            "T": ident.base.T.tolist(),
        },
        "validation": {
            "torque_rms_nm": ident.validation_torque_rms,
            "residual_rms_nm": ident.validation_rms,
            "residual_fraction": {
                k: v / ident.validation_torque_rms for k, v in ident.validation_rms.items()
            },
        },
        "structure": {
            "rod_inertia_deficit_kg_m2": ident.rod_deficit,
            "mass_matrix_relative_difference_mean": ident.mass_mismatch[0],
            "mass_matrix_relative_difference_max": ident.mass_mismatch[1],
            "note": "each rod's inertia about its centre beyond its two end masses: no lumped "
            "parameter represents it",
        },
        "excitation": ident.excitation.to_dict(),
        "validation_trajectory": ident.validation.to_dict(),
    }


def write_identification(ident: Identification, out_dir: Path, source: str) -> list[Path]:
    """Write identified.yaml and torques.png into out_dir; the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "identified.yaml"
    write_bytes_atomic(path, yaml.safe_dump(document(ident, source), sort_keys=False).encode())
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for j, ax in enumerate(axes):
        ax.plot(ident.t_validation, ident.measured[:, j], "k", lw=1.2, label="measured")
        ax.plot(
            ident.t_validation, ident.predicted["iv"][:, j], "C0--", lw=1, label="identified (IV)"
        )
        ax.plot(
            ident.t_validation, ident.predicted["paper"][:, j], "C3:", lw=1, label="paper model"
        )
        ax.set_ylabel(f"tau{j + 1} (N.m)")
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle("Validation trajectory: measured and predicted joint torques")
    fig.tight_layout()
    figure = out_dir / "torques.png"
    fig.savefig(figure, dpi=100)
    plt.close(fig)
    return [path, figure]
