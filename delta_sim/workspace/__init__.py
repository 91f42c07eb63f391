"""The robot's workspace: which platform positions are reachable, by which assembly branch,
how far from the inverse and direct singularities and within the joint and torque limits.

Modules, in the order the analysis builds up: `grid` (the reachable set and the cell-centred
grids), `spec` (the robot, the conditions and the home pose), `measures` (every pointwise
measure: assembly mode, singularity measures, conditioning, force and acceleration capability),
`regions` (the usable region, volumes, the largest box and cylinder), `loci` (the singularity
loci and distances to them), `trajectory` (a reference checked against the workspace) and
`analysis` (all of it for one robot, as workspace.json reports it); then its output files
(`output`), slice figures (`plots`) and a recording to view in Rerun (`recording`).

May import: `delta_sim._types`, `delta_sim.model`, `delta_sim.plant`, `delta_sim.experiment`
(a scenario file as the robot to analyse and its reference to check), `delta_sim.recording`
(the check that a written .rrd reads back) and `delta_sim.runtime` (atomic files).
"""

__all__ = [
    "analysis",
    "grid",
    "loci",
    "measures",
    "output",
    "plots",
    "recording",
    "regions",
    "spec",
    "trajectory",
]
