# Ding et al. (2010) Sec. V-B, group 2: El-Dorado II climbing a uniform
# Toyoura slope (the slope parameter set).  The slope rises along +x;
# `terrasim experiment slope_climb` sweeps its angle over experiment.slopes_deg
# (the terrain becomes slope:<deg>).  `terrasim run slope_climb.yaml` runs 9 deg.
name: slope_climb
description: Group 2 - climbing 0-15 degree slopes of Toyoura sand.
rover: el_dorado_ii
soil: toyoura_slope
terrain: slope:9
initial_pose: {x: 0.5, y: 0.0, yaw: 0.0}
duration: 24.0
publish_rate: 50
inputs:
  schedule:
    - duration: 0.5                      # stand: settle (the wheel motors hold)
    - wheel_speeds: 1.0                  # rad/s on every wheel, uphill
experiment:
  kind: slope_climb
  slopes_deg: [0, 3, 6, 9, 12, 15]
  steady_from: 16.0
