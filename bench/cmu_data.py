"""Derive docs/data/cmu_grouser_steady.csv from the CMU Robomechanics Lab data.

Source: robomechanics/3d-terramechanics (MIT licence, Copyright 2022 Catherine
Pavlov, Carnegie Mellon University), ``raw-data-processing/all_grouser_data.mat``:
one struct per steady trial of the grousered K10-mini wheel (r = 58 mm,
b = 50 mm, grousers 5 mm, ``terramechanics/set_rover_params.m``) driven on a
single-wheel test bed at carriage speed V_x = 10 mm/s, wheel surface speed
V_ry (0-100 mm/s) and slip angle beta (0-90 deg).  Column meanings from their
``raw-data-processing/read_ft_speed_data.m`` and ``plot_all_raw_data.m``:
``avg_F{x,y,z}`` mean force-torque sensor readings (N) over the steady window
(70-75 s), ``avg_Z`` wheel height (mm; depth = -avg_Z), ``avg_Vx``,
``avg_Vry`` (mm/s), ``avg_angle`` (deg), ``slip = (V_ry - 10)/max(10, V_ry)``;
their plots take tractive force = -avg_Fy, load = -avg_Fz.

Conversion to this project's conventions (SI, docs/terramechanics.md):
F_DP = -avg_Fy, F_N = -avg_Fz, sinkage = -avg_Z / 1000, skid = avg_angle (rad),
F_S = -avg_Fx (the side force opposes the lateral slide, as in our model),
slip recomputed with the velocity component along the wheel heading:
s = (V_ry - V_x cos beta) / max(V_ry, V_x cos beta) (the paper's definition;
theirs uses V_x itself; the two agree at beta = 0).  ``repeat`` numbers the
repeated trials of one (V_ry, beta) pair in file order.

Usage: python bench/cmu_data.py all_grouser_data.mat > docs/data/cmu_grouser_steady.csv
"""
import math
import sys

import scipy.io as sio

HEADER = """# Steady single-wheel test-bed points, grousered K10-mini wheel (r = 0.058 m, b = 0.05 m,
# grouser height 0.005 m), derived by bench/cmu_data.py from all_grouser_data.mat of
# robomechanics/3d-terramechanics (https://github.com/robomechanics/3d-terramechanics).
# Copyright 2022 Catherine Pavlov, Carnegie Mellon University. MIT licence: Permission is
# hereby granted, free of charge, to any person obtaining a copy of this software and
# associated documentation files (the "Software"), to deal in the Software without
# restriction, including without limitation the rights to use, copy, modify, merge, publish,
# distribute, sublicense, and/or sell copies of the Software, and to permit persons to whom
# the Software is furnished to do so, subject to the following conditions: The above copyright
# notice and this permission notice shall be included in all copies or substantial portions
# of the Software. THE SOFTWARE IS PROVIDED "AS IS", WITHOUT WARRANTY OF ANY KIND.
# Units SI; conventions of docs/terramechanics.md (see bench/cmu_data.py).
"""


def main(path):
    d = sio.loadmat(path, squeeze_me=True, struct_as_record=False)['all_results']
    seen = {}
    rows = []
    for r in d:
        key = (int(r.Vry), int(r.beta))
        seen[key] = seen.get(key, 0) + 1
        vx = float(r.avg_Vx)
        vry = float(r.avg_Vry) if r.Vry != 0 else 0.0
        beta = math.radians(float(r.avg_angle))
        u = vx * math.cos(beta)
        slip = (vry - u) / max(abs(vry), abs(u))
        rows.append((slip, -float(r.avg_Z) / 1000.0, -float(r.avg_Fz), -float(r.avg_Fy), beta,
                     -float(r.avg_Fx), seen[key], int(r.Vry), int(r.beta), float(r.slip),
                     float(r.std_Fx), float(r.std_Fy), float(r.std_Fz), float(r.std_Z) / 1000))
    rows.sort(key=lambda x: (x[8], x[7], x[6]))
    out = sys.stdout
    out.write(HEADER)
    out.write('slip,sinkage,F_N,F_DP,skid,F_S,repeat,V_ry_mm_s,beta_deg,slip_cmu,'
              'std_side,std_traction,std_load,std_sinkage\n')
    for r in rows:
        out.write(','.join(f'{v:.6g}' if isinstance(v, float) else str(v) for v in r) + '\n')


if __name__ == '__main__':
    main(sys.argv[1])
