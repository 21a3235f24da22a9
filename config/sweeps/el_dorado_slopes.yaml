# Where can El-Dorado II go?  Slopes 0-25 deg in 2.5 deg steps, driven uphill,
# downhill and across; three soils; eight seeds of mildly rough terrain each:
# 11 x 3 x 3 x 8 = 792 runs.  `terrasim sweep el_dorado_slopes --out DIR`
# (file format: terrasim_ros/sweep/spec.py; README "Mobility sweeps").
name: el_dorado_slopes
description: >-
  El-Dorado II on 0-25 degree slopes of three soils, uphill, downhill and
  across, 8 rough seeds each; success = 0.5 m of progress in 20 s, not stuck.
rover: el_dorado_ii
soil: [toyoura_slope, dry_sand_lll, hit_lss1]
terrain:
  slope_deg: {start: 0, stop: 25, step: 2.5}
  direction: [uphill, downhill, across]
  rough_seed: {start: 0, stop: 7}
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
