"""The compiled kernels against the pure-Python/numpy code they replace (same arithmetic)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from delta_sim.compiled import kernels
from delta_sim.control.fuzzy import FuzzyEngine, FuzzySystem
from delta_sim.experiment.scenario import load_scenario, parse_scenario
from delta_sim.model import kinematics
from delta_sim.model.fastmodel import FastModel
from delta_sim.model.params import PAPER_PARAMS, Geometry, Masses, RobotParams
from delta_sim.sim.closed_loop import simulate_batch
from delta_sim.sim.metrics import metrics_of

pytestmark = pytest.mark.skipif(not kernels.ENABLED, reason="compiled kernels disabled")
OTHER = RobotParams(
    geometry=Geometry(r=0.21, a=0.23, b=0.31, h=0.07, phi=(0.1, 2.2, 4.1)),
    masses=Masses(m_p=0.9, m_a=0.45, m_b=0.07, g=9.81),
)


def test_model_kernel_is_bit_identical_to_the_single_state_fast_model() -> None:
    rng = np.random.default_rng(11)
    models, qs = [], []
    while len(qs) < 300:
        params = PAPER_PARAMS if len(qs) % 2 else OTHER
        p = rng.uniform([-0.15, -0.15, -0.36], [0.15, 0.15, -0.2])
        try:
            qs.append(kinematics.actuated_angles(p, params.geometry, "out"))
        except kinematics.UnreachableError:
            continue
        models.append(FastModel(params))
    q, qdot = np.array(qs), rng.normal(0.0, 2.0, (300, 3))
    constants = np.array([m._k for m in models])
    M, H = np.empty((300, 3, 3)), np.empty((300, 3))
    ok = kernels.model_terms(constants, q, qdot, M, H)
    assert ok.all()
    for i, model in enumerate(models):
        ref = model(q[i], qdot[i])
        np.testing.assert_array_equal(M[i], ref.M)
        np.testing.assert_array_equal(H[i], ref.H)


def test_model_kernel_flags_the_degenerate_rows_only_and_computes_the_rows_after_them() -> None:
    """Rows not finite in each joint (NaN, +-inf) and unreachable (q = 0: the rods cannot
    meet) are ok False, for the single-state path to decide; each regular row, before or
    after them, is ok and bit for bit the single-state model."""
    model = FastModel(PAPER_PARAMS)
    good = np.array([-0.96, -1.07, -1.03])
    bad = [
        [np.nan, -1.07, -1.03], [-0.96, np.inf, -1.03], [-0.96, -1.07, -np.inf],
        [np.inf, -1.07, -1.03], [-0.96, np.nan, -1.03], [0.0, 0.0, 0.0],
    ]  # fmt: skip
    q = np.array([row for i, b in enumerate(bad) for row in (good + 0.01 * i, b)] + [good])
    qdot = np.tile([0.3, -0.2, 0.1], (len(q), 1))
    M, H = np.empty((len(q), 3, 3)), np.empty((len(q), 3))
    ok = kernels.model_terms(np.array([model._k] * len(q)), q, qdot, M, H)
    np.testing.assert_array_equal(ok, [True, False] * len(bad) + [True])
    for i in np.flatnonzero(ok):
        ref = model(q[i], qdot[i])
        np.testing.assert_array_equal(M[i], ref.M)
        np.testing.assert_array_equal(H[i], ref.H)


@pytest.mark.parametrize("n_points", [13, 201, 241])
def test_fuzzy_kernel_equals_the_numpy_engine_on_edges_out_of_range_and_nan(n_points) -> None:
    engine = FuzzyEngine(FuzzySystem(n_points=n_points))
    rng = np.random.default_rng(n_points)
    grid = np.linspace(-1.0, 1.0, n_points)
    peaks = np.linspace(-1.0, 1.0, 7)
    special = [np.inf, -np.inf, np.nan, 0.0, 1.0, -1.0, 1.7, -3.0]
    e = np.concatenate([rng.uniform(-1.3, 1.3, 4000), grid, np.repeat(peaks, 7), special])
    edot = np.concatenate([rng.uniform(-1.3, 1.3, 4000), grid[::-1], np.tile(peaks, 7),
                           special[::-1]])  # fmt: skip
    ours = kernels.fuzzy_evaluate(engine.kernel_tables, e, edot)
    numpy_engine = engine.evaluate_numpy(e, edot)
    np.testing.assert_array_equal(np.isnan(ours), np.isnan(numpy_engine))
    np.testing.assert_allclose(ours, numpy_engine, rtol=0, atol=1e-14, equal_nan=True)
    # One evaluation does not depend on the others of the call.
    alone = [kernels.fuzzy_evaluate(engine.kernel_tables, e[i : i + 1], edot[i : i + 1])[0]
             for i in range(0, len(e), 97)]  # fmt: skip
    np.testing.assert_array_equal(alone, ours[::97])


def test_fuzzy_kernel_repeated_inputs_give_each_evaluation_alone_bit_for_bit() -> None:
    # The kernel reuses the previous row's result when the clipped inputs repeat (the three
    # gains of a joint with shared scalings): rows that repeat, clip to the same edge, or differ
    # only in the sign of zero must each equal the same input evaluated alone.
    engine = FuzzyEngine()
    rng = np.random.default_rng(5)
    pairs = rng.uniform(-1.2, 1.2, (200, 2))
    e = np.repeat(pairs[:, 0], 3)
    edot = np.repeat(pairs[:, 1], 3)
    edges = [(1.7, 0.3), (3.0, 0.3), (0.0, 0.25), (-0.0, 0.25), (0.4, 0.0), (0.4, -0.0),
             (np.nan, 0.1), (np.nan, 0.1), (-1.0, -1.0), (-5.0, -1.0)]  # fmt: skip
    e = np.concatenate([e, [x for x, _ in edges]])
    edot = np.concatenate([edot, [y for _, y in edges]])
    ours = kernels.fuzzy_evaluate(engine.kernel_tables, e, edot)
    alone = [kernels.fuzzy_evaluate(engine.kernel_tables, e[i : i + 1], edot[i : i + 1])[0]
             for i in range(len(e))]  # fmt: skip
    np.testing.assert_array_equal(ours, alone)
    assert np.array_equal(np.signbit(ours), np.signbit(alone))
    np.testing.assert_allclose(ours, engine.evaluate_numpy(e, edot), rtol=0, atol=1e-14)


def test_the_interpolation_kernel_is_numpy_interp_at_the_ends_inside_and_through_infinities():
    """_interp (the fuzzy kernel's crossing positions) against numpy.interp itself: below,
    at and above both ends, at every knot, between knots, and where an infinite value makes
    numpy's formula NaN (its retry from the right knot, a flat infinite segment, opposite
    infinities and NaN values)."""
    rng = np.random.default_rng(4)
    xp = np.cumsum(rng.uniform(0.1, 1.0, 9)) - 2.0
    fp = rng.normal(size=9)
    inside = rng.uniform(xp[0], xp[-1], 200)
    x = np.concatenate([inside, xp, xp - 1e-9, xp + 1e-9, [xp[0] - 5.0, xp[-1] + 5.0]])
    infinite = (
        np.array([0.0, np.inf, np.inf, 1.0, -np.inf, 2.0, 3.0, np.inf, 4.0]),
        np.array([0.0, np.inf, -np.inf, 1.0, -np.inf, np.inf, 2.0, np.nan, np.nan]),
    )
    for values in (fp, *infinite):
        ours = np.array([kernels._interp(float(v), xp, values) for v in x])
        np.testing.assert_array_equal(ours, np.interp(x, xp, values))


def _saturating_jobs():
    """disturbance.yaml's four controllers (PD, PID, Fuzzy-PD, Fuzzy-PID) on actuators of 2 N.m,
    with sensor noise and bias, 0.3 kg more payload from 0.3 s and joint 2 lost at 1.2 s: the torque
    saturates on about a third of the steps, the integrators' anti-windup acts, and the PD
    and PID runs diverge after the loss (so a stop is compared too)."""
    from tests.test_batch import ROOT

    data = load_scenario(ROOT / "scenarios" / "disturbance.yaml").model_dump(mode="json")
    data["duration"] = 1.5
    data["plant"]["torque_limit"] = SATURATING_LIMIT
    data["noise"] = {
        "q_std": 2e-4,
        "qdot_std": 5e-3,
        "q_bias": [5e-4, 0.0, -5e-4],
        "qdot_bias": [0.01, -0.01, 0.02],
    }
    data["faults"] = {
        "payload_changes": [{"time": 0.3, "extra_kg": 0.3}],
        "actuator_losses": [{"time": 1.2, "joint": 2}],
    }
    return parse_scenario(data, "saturating").jobs()


SATURATING_LIMIT = 2.0


def _realistic_jobs():
    """disturbance.yaml's four controllers on the realistic plant with the implicitfast
    integrator (the loop's half-step readout), industrial sensing (encoders, a filtered
    velocity, a delay) and drives (DC motors: another ctrl scale, a command delay, torque
    noise, friction), and sensor noise with a bias on each channel."""
    from tests.test_batch import ROOT

    data = load_scenario(ROOT / "scenarios" / "disturbance.yaml").model_dump(mode="json")
    data["duration"] = 1.3
    data["plant"]["integrator"] = "implicitfast"
    data["sensing"] = {"preset": "industrial"}
    data["actuation"] = {"preset": "industrial"}
    data["noise"] = {
        "q_std": 1e-4, "qdot_std": 2e-3, "q_bias": [1e-3, -2e-3, 5e-4],
        "qdot_bias": [0.01, -0.02, 0.015],
    }  # fmt: skip
    return parse_scenario(data, "realistic").jobs()


def _wrench_jobs():
    """platform_torque.yaml with a platform force and a platform torque of three distinct
    non-zero components each, from 0.2 s, beside joint torques: every component of the
    disturbance write lands in its own slot or the runs differ."""
    from tests.test_batch import ROOT

    data = load_scenario(ROOT / "scenarios" / "platform_torque.yaml").model_dump(mode="json")
    data["duration"] = 0.6
    step = {"kind": "step", "start": 0.2}
    data["disturbances"] = [
        {"target": "platform_force", "magnitude": [1.5, -2.0, 2.5], "profile": step},
        {"target": "platform_torque", "magnitude": [0.3, -0.2, 0.25], "profile": step},
        {"target": "joint_torque", "magnitude": [0.4, 0.6, -0.5], "profile": step},
    ]
    return parse_scenario(data, "wrench").jobs()


@pytest.mark.parametrize(
    "name",
    ["disturbance", "faults", "model_mismatch", "platform_torque", "saturating", "wrench",
     "realistic"],
)  # fmt: skip
def test_the_closed_loop_with_kernels_equals_the_pure_numpy_loop(name, monkeypatch) -> None:
    """Every controller kind, noise, faults and a wrong model, and runs that saturate, lose an
    actuator and change payload: the same runs with the compiled kernels and with
    DELTA_SIM_KERNELS=numpy's path agree to rounding (1e-11 relative)."""
    from tests.test_batch import ROOT, shortened

    if name == "saturating":
        jobs = _saturating_jobs()
    elif name == "wrench":
        jobs = _wrench_jobs()
    elif name == "realistic":
        jobs = _realistic_jobs()
        assert all(not j.config.sensing.ideal for j in jobs)
    else:
        jobs = shortened(ROOT / "scenarios" / f"{name}.yaml", 1.5).jobs()
    compiled = simulate_batch(jobs, nthread=2)
    monkeypatch.setattr(kernels, "ENABLED", False)
    plain = simulate_batch(jobs, nthread=2)
    for a, b in zip(compiled, plain, strict=True):
        assert (a.n, a.status, a.message) == (b.n, b.status, b.message)
        for field in ("q", "qdot", "tau", "tau_command", "gains", "p"):
            # Rounding differences (the kernel's sums vs numpy's matrix products, ~1e-16) carried
            # through 1500 closed-loop steps: 1e-11 of the signal's own scale (a sample near a
            # zero crossing carries the rounding of the signal, not of its own small value).
            ours, theirs = getattr(a, field), getattr(b, field)
            scale = float(np.max(np.abs(theirs), initial=0.0))
            np.testing.assert_allclose(
                ours, theirs, rtol=1e-11, atol=1e-12 + 1e-11 * scale, err_msg=field
            )
        # qacc goes through the stiff loop-closure constraints (solref 2 ms): rounding-level
        # differences of the state (1e-16 m) move it by ~1e-9 rad/s^2 of ~50.
        np.testing.assert_allclose(a.qddot, b.qddot, rtol=1e-7, atol=1e-9)
        if name == "saturating":
            # The comparison covers saturated steps (the anti-windup branch), the lost joint's
            # zero torque and the heavier platform: without them it proves nothing about them.
            saturated = np.mean(np.any(np.abs(b.tau_command) > SATURATING_LIMIT, axis=1))
            assert saturated > 0.1, (b.controller, saturated)
            assert b.t[-1] > 1.25
            lost = b.t > 1.2 + 1e-9
            assert np.all(b.tau[lost, 1] == 0.0) and np.any(b.tau_command[lost, 1] != 0.0)
        ma, mb = metrics_of(a).to_dict(), metrics_of(b).to_dict()
        for key, value in ma.items():
            if isinstance(value, float):
                assert value == pytest.approx(mb[key], rel=1e-11, abs=1e-12), key
            elif isinstance(value, list):
                np.testing.assert_allclose(value, mb[key], rtol=1e-11, atol=1e-12)


def test_the_numba_cache_moves_to_the_user_cache_when_the_package_is_read_only(
    monkeypatch, tmp_path
) -> None:
    import tempfile

    def read_only(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(tempfile, "NamedTemporaryFile", read_only)
    kernels._cache_dir()
    assert kernels.os.environ["NUMBA_CACHE_DIR"] == str(tmp_path / "delta_sim" / "numba")
    monkeypatch.setenv("NUMBA_CACHE_DIR", "/somewhere/else")
    kernels._cache_dir()  # a user's own setting wins
    assert kernels.os.environ["NUMBA_CACHE_DIR"] == "/somewhere/else"


def _import_kernels_on_a_terminal(cache: Path) -> str:
    """stderr of `import delta_sim.compiled.kernels` in a fresh interpreter whose stderr is a
    terminal (a pseudo-terminal) and whose numba cache is `cache`."""
    import os
    import pty
    import subprocess
    import sys

    leader, follower = pty.openpty()
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    env.pop("DELTA_SIM_KERNELS", None)
    proc = subprocess.run(
        [sys.executable, "-c", "import delta_sim.compiled.kernels"],
        stderr=follower,
        env=env,
        cwd=Path(__file__).parent.parent,
        timeout=120,
    )
    os.close(follower)
    chunks = []
    while True:
        try:
            chunk = os.read(leader, 4096)
        except OSError:
            break
        if not chunk:
            break
        chunks.append(chunk)
    os.close(leader)
    assert proc.returncode == 0
    return b"".join(chunks).decode()


def test_a_cold_cache_is_announced_once_on_a_terminal_and_a_warm_one_is_not(tmp_path) -> None:
    cold = _import_kernels_on_a_terminal(tmp_path)
    assert cold.strip() == kernels.COMPILING
    # piped (a log, CI): nothing
    import os
    import subprocess
    import sys

    piped = subprocess.run(
        [sys.executable, "-c", "import delta_sim.compiled.kernels"],
        capture_output=True,
        text=True,
        env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)},
        timeout=120,
    )
    assert piped.returncode == 0 and piped.stderr == ""
    # numba's index files of this module, wherever in the cache folder, make it warm
    (tmp_path / "somewhere").mkdir()
    (tmp_path / "somewhere" / "kernels._fuzzy-239.py311.nbi").write_bytes(b"")
    assert _import_kernels_on_a_terminal(tmp_path).strip() == ""
