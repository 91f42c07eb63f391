# The fastest pick-and-place cycle each controller holds, per payload: the datasheet table.
# Each study under studies/cycle_time/ tunes trajectory.scale (the same 25/305/25 mm path run
# scale times faster: speed * scale, acceleration * scale^2, jerk * scale^3) per controller
# with the objective min_cycle_time: the shortest cycle whose run completes, settles within
# 0.2 mm at every pick and place before its 200 ms dwell ends and never commands the 10 N.m
# torque limit, on the realistic plant with industrial sensing and drives. The suite then runs
# each answer again (feasible) and 5 % faster (tight: it must fail a constraint), and writes
# NAME.parquet, NAME.summary.json and NAME.png (cycle time against payload).
#   python -m delta_sim study studies/cycle_time.yaml --out runs/studies
name: cycle_time
description: "Shortest pick-and-place cycle per controller that settles within 0.2 mm, at 0, 0.5 and 1 kg"
report: cycle_time
studies:
  - cycle_time/payload_0.yaml
  - cycle_time/payload_05.yaml
  - cycle_time/payload_1.yaml
