"""The `identify` command: identify a scenario's plant (delta_sim.identification.experiment)
and write DIR/identified.yaml, DIR/torques.png and DIR/identification.rrd; with --compare, run
the scenario's controller entries on the paper's, the identified and the true model
(delta_sim.identification.comparison)."""

from __future__ import annotations

import argparse
from pathlib import Path

from delta_sim.cli.exits import EXIT_OK, EXIT_OUTPUT, EXIT_SCENARIO, error

__all__ = ["cmd_identify"]


def cmd_identify(args: argparse.Namespace) -> int:
    from delta_sim.experiment.runner import ScenarioResults, write_results
    from delta_sim.experiment.scenario import ScenarioError, load_scenario
    from delta_sim.identification import experiment
    from delta_sim.plant.plant import Plant
    from delta_sim.runtime.atomic import OutputError
    from delta_sim.sim.metrics import metrics_of

    if args.plants:
        return _plants(args)
    try:
        scenario = load_scenario(args.scenario)
        ident = experiment.identify(scenario, seed=args.seed, exact=args.exact)
    except (ScenarioError, experiment.IdentificationError) as exc:
        return error(str(exc), EXIT_SCENARIO)
    out: Path = args.out
    try:
        paths = experiment.write_identification(ident, out, str(args.scenario))
        named = scenario.replace(name="identification")
        results = ScenarioResults(
            named, ident.runs, [metrics_of(r) for r in ident.runs],
            Plant(scenario.plant_spec()).model,
            {r.controller: experiment.IdentificationPD() for r in ident.runs}, False,
            str(args.scenario),
        )  # fmt: skip
        rrd, _ = write_results(results, out)
        paths.append(rrd)
    except (OutputError, OSError) as exc:
        return error(f"cannot write {out}: {exc}", EXIT_OUTPUT)
    doc = experiment.document(ident, str(args.scenario))
    print(f"identified {scenario.name}: {ident.base.count} base parameters, "
          f"condition number {ident.condition:.1f}")  # fmt: skip
    print(f"{'base':6s} {'true':>11s} {'IV':>11s} {'std':>9s} {'error %':>8s} {'paper':>11s}")
    for row in doc["base_parameters"]:
        rel = row["relative_error"]
        rel_text = f"{100 * rel:8.2f}" if rel is not None else f"{row['error']:8.2g}"
        print(f"{row['name']:6s} {row['true']:11.4g} {row['iv']:11.4g} {row['iv_std']:9.2g} "
              f"{rel_text} {row['paper']:11.4g}")  # fmt: skip
    frac = doc["validation"]["residual_fraction"]
    print("validation torque residual RMS / torque RMS: "
          + ", ".join(f"{k} {100 * v:.2f} %" for k, v in frac.items()))  # fmt: skip
    mean, worst = ident.mass_mismatch
    print(f"model structure: the lumped model with the true parameters differs from the plant's "
          f"inertia by {100 * mean:.1f} % (max {100 * worst:.1f} %): each rod's own inertia, "
          f"{ident.rod_deficit:.3g} kg m^2 per rod, is no lumped parameter")  # fmt: skip
    print("wrote " + ", ".join(str(p) for p in paths))
    if args.compare:
        from delta_sim.identification.comparison import compare_models

        result = compare_models(scenario, ident.base, ident.estimates["iv"].beta)
        print(
            "computed torque on each model, IAE sum (rad s) on the scenario's plant and reference:"
        )
        print("\n".join(result.lines()))
    return EXIT_OK


def _plants(args: argparse.Namespace) -> int:
    """identify --plants N: N random plants, each identified, the three models compared."""
    import json

    from delta_sim.experiment.scenario import ScenarioError, load_scenario
    from delta_sim.identification import experiment
    from delta_sim.identification.plants import compare_over_plants

    try:
        scenario = load_scenario(args.scenario)
        result = compare_over_plants(scenario, args.plants, seed=args.seed)
    except (ScenarioError, experiment.IdentificationError) as exc:
        return error(str(exc), EXIT_SCENARIO)
    out: Path = args.out
    try:
        out.mkdir(parents=True, exist_ok=True)
        path = out / "plants.json"
        doc = {"scenario_file": str(args.scenario), "seed": args.seed, "rows": result.rows,
               "summary": result.summary()}  # fmt: skip
        path.write_text(json.dumps(doc, indent=2) + "\n")
    except OSError as exc:
        return error(f"cannot write {out}: {exc}", EXIT_OUTPUT)
    print("\n".join(result.lines()))
    print(f"wrote {path}")
    return EXIT_OK
