# The reduced variant of el_dorado_slopes.yaml used for the mobility map in
# docs/validation.md: slopes every 5 deg and 2 rough seeds (6 x 3 x 3 x 2 =
# 108 runs); otherwise identical.  `terrasim sweep el_dorado_slopes_quick --out DIR`.
name: el_dorado_slopes_quick
description: >-
  Reduced el_dorado_slopes: 0-25 degree slopes every 5 degrees, three soils,
  uphill, downhill and across, 2 rough seeds each; success = 0.5 m of progress in 20 s, not stuck.
rover: el_dorado_ii
soil: [toyoura_slope, dry_sand_lll, hit_lss1]
terrain:
  slope_deg: {start: 0, stop: 25, step: 5}
  direction: [uphill, downhill, across]
  rough_seed: [0, 1]
  rms_height: 0.01            # m
  correlation_length: 0.5     # m
command:
  speed: 0.05                 # m/s
  turn: 0.0                   # rad/s
duration: 20.0                # s, time limit of a run
goal_distance: 0.5            # m of progress along the initial heading
stop_at_goal: true
sample_rate: 20               # Hz
immobilised: {window: 4.0, fraction: 0.1}
