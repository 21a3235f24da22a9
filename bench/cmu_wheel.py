"""Fit the paper's wheel-soil model to CMU single-wheel data; predict held-out trials.

Data: docs/data/cmu_grouser_steady.csv (bench/cmu_data.py; robomechanics/
3d-terramechanics, MIT).  Fit (terrasim identify's least squares) on repeats 1
and 2 of every (slip, skid) pair at skid 0-30 deg; predict repeat 3, and the
skid 45-90 deg points the fit never saw.  Two predictions: at the measured
sinkage (forces only), and a full prediction from the measured load alone
(sinkage from terramechanics.steady_state_sinkage, then the forces there).
Prints the identified soil and the error tables of docs/validation.md.
Run: .venv/bin/python bench/cmu_wheel.py [--out soil.yaml]
"""
import argparse
import math
from pathlib import Path

import numpy as np

from terrasim_ros.analysis.identify import (Points, WheelGeometry, identify, load_csv, predict,
                                            write_soil)
from terrasim_ros.core import terramechanics as tm
from terrasim_ros.core.soil import load_soil

DATA = Path(__file__).resolve().parent.parent / 'docs' / 'data' / 'cmu_grouser_steady.csv'
#: K10-mini grousered wheel, terramechanics/set_rover_params.m (r_s = r + h_g there)
WHEEL = WheelGeometry(radius=0.058, width=0.05, lug_height=0.005, shearing_radius=0.063,
                      deformation_radius=0.063)
FIT = ['K_s', 'n0', 'n1', 'c', 'phi', 'k', 'k_y']
START = 'toyoura_flat'


def _extra(path):
    import csv
    with open(path) as f:
        rows = list(csv.DictReader(r for r in f if not r.startswith('#')))
    return (np.array([int(r['repeat']) for r in rows]),
            np.array([float(r['beta_deg']) for r in rows]))


def full_prediction(points, soil):
    z = np.full(len(points), np.nan)
    for i in range(len(points)):
        try:
            z[i] = tm.steady_state_sinkage(load=float(points.F_N[i]), slip=float(points.slip[i]),
                                           soil=soil, **WHEEL.kwargs())
        except ValueError:
            pass
    ok = np.isfinite(z)
    p2 = Points(**{**points.__dict__, 'sinkage': np.where(ok, z, 0.01)})
    pr = predict(p2, WHEEL, soil)
    return z, {k: np.where(ok, v, np.nan) for k, v in pr.items()}


def table(name, points, soil, mask_sets):
    pr = predict(points, WHEEL, soil)
    z, full = full_prediction(points, soil)
    rng = {'F_DP': np.ptp(points.F_DP), 'F_S': np.ptp(points.F_S),
           'sinkage': np.ptp(points.sinkage)}
    print(f'\n{name}: RMS error (and as % of the measured range over these points)')
    print('| points | n | F_DP at measured z (N) | F_S at measured z (N) | F_DP full (N) | '
          'F_S full (N) | sinkage full (mm) | no steady sinkage |')
    print('|---|---|---|---|---|---|---|---|')
    for label, m in mask_sets:
        if not m.any():
            continue

        def rms(a, b):
            d = (a - b)[m]
            d = d[np.isfinite(d)]
            return math.sqrt(np.mean(d ** 2)) if d.size else math.nan
        cells = [rms(pr['F_DP'], points.F_DP), rms(pr['F_S'], points.F_S),
                 rms(full['F_DP'], points.F_DP), rms(full['F_S'], points.F_S),
                 1000 * rms(z, points.sinkage)]
        pct = [cells[0] / rng['F_DP'], cells[1] / rng['F_S'], cells[2] / rng['F_DP'],
               cells[3] / rng['F_S'], cells[4] / 1000 / rng['sinkage']]
        print(f'| {label} | {int(m.sum())} | ' + ' | '.join(
            f'{c:.2f} ({100 * p:.0f} %)' for c, p in zip(cells, pct)) +
            f' | {int((~np.isfinite(z))[m].sum())} |')


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--out', default=None)
    args = ap.parse_args()
    pts = load_csv(DATA)
    rep, beta = _extra(DATA)
    fitset = (beta <= 30) & (rep <= 2)
    held = (beta <= 30) & (rep == 3)
    large = beta > 30
    start = load_soil(START)
    res = identify(pts.subset(fitset), WHEEL, start, FIT)
    print(f'fit on {int(fitset.sum())} points (repeats 1-2, skid 0-30 deg); start {start.name}')
    for n in res.fitted:
        print(f'  {n:20s} {res.values[n]:12.5g}  +- {res.se[n]:.3g}')
    for n in res.undetermined:
        print(f'  {n:20s} undetermined (relative standard error {res.rel_se[n]:.3g}); '
              f'soil keeps {res.written.get(n, res.initial[n]):.5g}')
    for note in res.notes:
        print('  ' + note)
    print('  correlation (all free: ' + ', '.join(res.names) + '):\n',
          np.array2string(res.corr_all, precision=2, suppress_small=True))
    print('  fit RMS:', {k: None if v is None else round(v, 3) for k, v in res.rms.items()})
    soil = res.soil
    H = pts.subset(held)
    hs = H.slip
    hb = np.degrees(H.skid)
    table('held-out repeat 3, skid 0-30 deg', H, soil, [
        ('all', np.ones(len(H), bool)), ('driving s >= 0', hs >= 0),
        ('braking s < 0', hs < 0), ('skid 0', np.abs(hb) < 5), ('skid 15', np.abs(hb - 15) < 5),
        ('skid 30', np.abs(hb - 30) < 5)])
    L = pts.subset(large)
    lb = np.degrees(L.skid)
    table('never fitted: skid 45-90 deg (all repeats)', L, soil, [
        ('skid 45', np.abs(lb - 45) < 5), ('skid 60', np.abs(lb - 60) < 5),
        ('skid 75', np.abs(lb - 75) < 5), ('skid 90', np.abs(lb - 90) < 5)])
    if args.out:
        write_soil(res, args.out, data_desc='CMU grousered wheel, repeats 1-2, skid 0-30 deg '
                                            '(docs/data/cmu_grouser_steady.csv)')
        print('soil:', args.out)


if __name__ == '__main__':
    main()
