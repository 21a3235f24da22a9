# Ding et al. (2010) Sec. V-B, group 1: El-Dorado II on flat Toyoura sand
# pulling a counterweight.  The resistance is a constant backward force on
# the body (the segments with a non-zero external_force mark where it acts;
# `terrasim experiment drawbar_pull` sweeps its magnitude over
# experiment.resistance).  All four wheels run at one commanded speed.
# `terrasim run drawbar_pull.yaml` runs the single 30 N point.
name: drawbar_pull
description: Group 1 - drawbar pull against a 0-60 N resistance on flat Toyoura sand.
rover: el_dorado_ii
soil: toyoura_flat
terrain: flat
initial_pose: {x: 0.0, y: 0.0, yaw: 0.0}
duration: 24.0
publish_rate: 50
inputs:
  schedule:
    - duration: 0.5                      # stand: settle on the sand, no load
    - wheel_speeds: 1.0                  # rad/s on every wheel (0.09 m/s at r = 0.09 m)
      external_force: [-30.0, 0.0, 0.0]  # N, inertial frame: backward (the counterweight)
experiment:
  kind: drawbar_pull
  resistance: [0, 10, 20, 30, 40, 50, 60]   # N
  steady_from: 16.0                         # s: steady-state averaging window start
