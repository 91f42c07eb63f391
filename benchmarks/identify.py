"""Wall time of the whole `identify` on the shipped scenario, against the issue's minute.

    python benchmarks/identify.py [--scenario scenarios/identification.yaml]

Runs ``python -m delta_sim identify SCENARIO --out <temporary folder>`` in this process (the
excitation's optimisation, the two closed-loop runs in one batch, processing, three estimates,
validation, identified.yaml, the figure and the recording) and prints the seconds it took, split
into the optimisation and the rest, with the target (under 60 s). Not part of the test suite.
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time

from delta_sim.cli.main import main
from delta_sim.experiment.scenario import load_scenario
from delta_sim.identification import base, excitation


def _optimisation_seconds(scenario_path: str) -> float:
    scenario = load_scenario(scenario_path)
    params = scenario.model_params()
    b = base.structural_base(scenario.plant_spec().params.geometry)
    limits = excitation.ExcitationLimits(torque=0.7 * scenario.plant.torque_limit)
    start = time.perf_counter()
    excitation.optimise_excitation(
        params, b, limits, period=2.0, harmonics=5, starts=2, iterations=400
    )
    return time.perf_counter() - start


def main_benchmark() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--scenario", default="scenarios/identification.yaml")
    args = parser.parse_args()
    print(f"{platform.processor() or platform.machine()}, python {platform.python_version()}")
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        code = main(["identify", args.scenario, "--out", out])
        total = time.perf_counter() - start
    optimisation = _optimisation_seconds(args.scenario)
    print(f"identify {args.scenario}: exit {code}, {total:.1f} s "
          f"(excitation optimisation alone {optimisation:.1f} s); target < 60 s: "
          f"{'met' if total < 60 else 'NOT met'}")  # fmt: skip


if __name__ == "__main__":
    main_benchmark()
