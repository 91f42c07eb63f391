"""Limits a scenario must stay within, so memory and time are bounded and known in advance.

Every run keeps its signals in memory until the files are written, so a scenario's memory is
its number of runs times its control steps. The numbers (README "Robustness"):

- physics timestep: TIMESTEP_MIN = 1e-5 s to TIMESTEP_MAX = 0.01 s;
- physics steps per control step: at most MAX_SUBSTEPS = 1000;
- control steps per run: at most MAX_CONTROL_STEPS = 3 600 001 (one hour at 1 kHz); the
  pre-run reference check evaluates 2 points per control step (8.4 us per step measured on
  the 2-core VM), so it costs at most ~30 s, a few percent of such a run;
- physics steps of the whole scenario (all runs): at most MAX_PHYSICS_STEPS = 100 000 000
  (about an hour of MuJoCo time at ~37 us per step on a 2-core VM);
- signal memory of the whole scenario: at most MEMORY_BUDGET = 1.5e9 bytes, estimated by
  signal_bytes() from the run loop's buffer layout (a test compares the estimate with the
  buffers a run really holds).
"""

from __future__ import annotations

__all__ = [
    "BYTES_PER_POSE_BODY",
    "BYTES_PER_STEP",
    "MAX_CONTROL_STEPS",
    "MAX_PHYSICS_STEPS",
    "MAX_SUBSTEPS",
    "MEMORY_BUDGET",
    "POSE_BODIES",
    "TIMESTEP_MAX",
    "TIMESTEP_MIN",
    "check_size",
    "control_steps",
    "signal_bytes",
]

TIMESTEP_MIN = 1e-5  # s
TIMESTEP_MAX = 0.01  # s
MAX_SUBSTEPS = 1000
MAX_CONTROL_STEPS = 3_600_001  # t = 0 .. 3600 s at 1 kHz
MAX_PHYSICS_STEPS = 100_000_000
MEMORY_BUDGET = 1.5e9  # bytes

# result.RunResult: t (1) + q, qdot, qddot, q_d, qdot_d, qddot_d, tau, tau_command, p, p_d
# (10 x 3) + gains (9) + disturbance (9) + loop closure (1) = 50 float64 per control step.
BYTES_PER_STEP = 50 * 8
# Per display pose: a position (3) and a quaternion (4) per body, float32 (what the recording
# keeps), and pose_t (float64).
BYTES_PER_POSE_BODY = 7 * 4
POSE_BODIES = 11  # bodies of models/delta_3rrpar other than the world


def control_steps(duration: float, control_rate: float) -> int:
    """Control instants of one run, t = 0 .. duration (as closed_loop.simulate counts them)."""
    return round(duration * control_rate) + 1


def signal_bytes(steps: int, runs: int, poses: int, bodies: int = POSE_BODIES) -> int:
    """Estimated bytes of the signal buffers of `runs` runs of `steps` control steps with
    `poses` display poses each."""
    return runs * (steps * BYTES_PER_STEP + poses * (bodies * BYTES_PER_POSE_BODY + 8))


def check_size(
    duration: float, timestep: float, control_rate: float, display_rate: float, runs: int
) -> None:
    """Raise ValueError (naming the fields, the values and the limit) unless a scenario of
    this size is within the limits above."""
    substeps = round(1.0 / (control_rate * timestep))
    if substeps > MAX_SUBSTEPS:
        raise ValueError(
            f"control_rate {control_rate:g} Hz with timestep {timestep:g} s is {substeps} physics "
            f"steps per control step; at most {MAX_SUBSTEPS} are allowed (raise control_rate)"
        )
    steps = control_steps(duration, control_rate)
    if steps > MAX_CONTROL_STEPS:
        raise ValueError(
            f"duration {duration:g} s at control_rate {control_rate:g} Hz is {steps} control "
            f"steps per run; at most {MAX_CONTROL_STEPS} are allowed"
        )
    physics = runs * (steps - 1) * substeps
    if physics > MAX_PHYSICS_STEPS:
        raise ValueError(
            f"{runs} runs of {duration:g} s at timestep {timestep:g} s are {physics:.3g} physics "
            f"steps; at most {MAX_PHYSICS_STEPS:.3g} are allowed per scenario"
        )
    pose_every = max(1, round(control_rate / display_rate))
    poses = (steps - 1) // pose_every + 1
    need = signal_bytes(steps, runs, poses)
    if need > MEMORY_BUDGET:
        raise ValueError(
            f"{runs} runs of {steps} control steps need about {need / 1e9:.2f} GB of signal "
            f"memory; the budget is {MEMORY_BUDGET / 1e9:.1f} GB (shorten duration, lower "
            f"control_rate or split the runs over several scenarios)"
        )
