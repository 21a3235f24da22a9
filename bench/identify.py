"""Soil identification from simulated, noisy bags: recovery, identifiability, replay.

For each soil (toyoura_flat, dry_sand_lll, lunar_regolith) El-Dorado II is
simulated (engine public API) in two experiment sets, as Ding et al. did:

* drawbar-pull sweep: flat ground, all wheels at 1 rad/s, a constant
  horizontal force on the body of -30, -15, 0, 15, 30 and 50 N (backward
  load; negative = towed forward), covering a drawbar pull-slip curve from
  its low/negative-slip end to as much load as the soil carries (on dry sand
  the rover cannot hold 50 N and slides back: that run gives no steady point);
  repeated at -15, 15 and 50 N with BALLAST = 15 kg on the payload plate
  (behind the centre: wheel loads 52-94 N become ~60-150 N), as a test bed
  repeats a sweep at several wheel loads: the load range is what separates
  K_s from n0;
* slope sweep: 5 and 10 deg slopes, all wheels at 1 rad/s;

each run DURATION = 12 s, recorded at 20 Hz into a terrasim bag with sensor
noise: F/T force N(0, 1 N) and moment N(0, 0.05 N m) on every wheel wrench,
sinkage N(0, 1 mm), wheel encoders quantised to 4096 counts/rev (rates from
the quantised positions).  ``terrasim identify``'s bag reader takes the
steady windows from SETTLE = 6 s on (slip-sinkage develops over a few
contact lengths: at 0.05 m/s a 6 s run was still sinking in its last
windows), and ``identify`` fits K_s, n0, n1, c, phi, k with the sinkage noise
declared (``sigma_sinkage`` = 1 mm, errors in variables) from a start soil =
the truth with those six moved (K_s x 0.7, n0 x 1.3, n1 + 0.3, c x 2 +
200 Pa, phi - 5 deg, k x 1.8); the others are at their true values.

Printed: identified vs true per soil (a parameter counts as identifiable only
if ``identify`` reports it determined: standard error <= 5 % of its value
with all six free), the notes (which values the soil file keeps), a held-out
check (the drawbar-pull fit predicting the slope set, against the truth
soil's RMS on the same points = the noise floor), an identifiability table
(which parameters the drawbar-pull set, the slope set and both determine),
and a replay check: a rough-terrain run (random:1, toyoura_flat truth)
replayed with the nominal (start) soil and with the soil identified from
both sets; the errors are RMS position errors over the span both replays
cover.  Relative errors of parameters whose truth is 0 (n1 of the Bekker
soils) are absolute.  Targets (issue 14): identifiable parameters within
10 %; the identified soil's replay error at most half the nominal's.

Last line:
``identify soils=<n> max_rel_err_identifiable=<x> replay_err_nominal_m=<a> replay_err_identified_m=<b>``
"""
from __future__ import annotations

import math
import shutil
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import os

for _v in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_v, '1')      # small SVDs: threads only contend on a shared machine

import numpy as np  # noqa: E402

SOILS = ('toyoura_flat', 'dry_sand_lll', 'lunar_regolith')
FIT = ['K_s', 'n0', 'n1', 'c', 'phi', 'k']
KEYS = ['K_s', 'n0', 'n1', 'cohesion', 'friction_angle_deg', 'k']
#: drawbar loads (N, backward force on the body; negative = towed forward, the
#: low- and negative-slip end of a drawbar pull-slip curve) and slopes (deg)
FORCES = (-30.0, -15.0, 0.0, 15.0, 30.0, 50.0)
SLOPES = (5, 10)
#: payload added (kg) for the drawbar-pull sweep at a higher wheel load
BALLAST = 15.0
BALLAST_FORCES = (-15.0, 15.0, 50.0)
#: sinkage noise of one sample (m), given to identify (errors in variables)
SIGMA_Z = 1e-3
DURATION = 12.0
SETTLE = 6.0
RATE = 20.0
COUNTS = 4096
FIELDS = ('time', 'base_position', 'base_quaternion', 'base_linear_velocity',
          'base_angular_velocity', 'joint_names', 'joint_positions', 'joint_velocities',
          'joint_efforts', 'wheel_names', 'wheel_wrenches', 'slip', 'skid', 'sinkage')


def record(path, rover, soil, terrain, *, wheel_speed=1.0, force=0.0, rng, duration=DURATION,
           twist=None, noise=True):
    """Simulate and record a noisy terrasim bag; returns the path (partial on failure)."""
    from terrasim_ros import ros_messages as rm
    from terrasim_ros.core.engine import SimulationError, Simulator
    from terrasim_ros.rosbag import BagWriter
    sim = Simulator(rover, soil, terrain)
    sim.reset(0.0, 0.0, 0.0)
    if twist is None:
        sim.set_wheel_speeds(np.full(rover.nw, wheel_speed))
    sim.set_external_force(np.array([-force, 0.0, 0.0]))
    spp = int(round(1.0 / (RATE * sim.dt)))
    wj = [list(rover.joint_names).index(w.joint) for w in rover.wheels]
    q_prev = None
    with BagWriter(path) as w:
        rm.add_topics(w, [s for s in rm.topic_table(rover.wheel_names, include_tf=False)
                          if s.name != rm.DIAGNOSTICS])
        w.write_message(rm.ROBOT_DESCRIPTION, rm.string_message(rover.urdf_xml), 0)
        for k in range(int(duration * RATE) + 1):
            if twist is not None:
                sim.set_body_twist(*twist(sim.time))
                w.write_message(rm.CMD_VEL, rm.twist_message(*twist(sim.time)),
                                rm.to_nanoseconds(sim.time))
            snap = sim.snapshot()
            d = {f: getattr(snap, f) for f in FIELDS}
            if noise:
                ww = np.array(snap.wheel_wrenches, dtype=float)
                ww[:, :3] += rng.normal(0.0, 1.0, (rover.nw, 3))
                ww[:, 3:] += rng.normal(0.0, 0.05, (rover.nw, 3))
                d['wheel_wrenches'] = ww
                d['sinkage'] = np.array(snap.sinkage) + rng.normal(0.0, 1e-3, rover.nw)
                qp = np.array(snap.joint_positions, dtype=float)
                qv = np.array(snap.joint_velocities, dtype=float)
                quant = np.round(qp[wj] * COUNTS / (2 * math.pi)) * 2 * math.pi / COUNTS
                qp[wj] = quant
                if q_prev is not None:
                    qv[wj] = (quant - q_prev) * RATE
                q_prev = quant
                d['joint_positions'] = qp
                d['joint_velocities'] = qv
            for topic, msg in rm.snapshot_messages(SimpleNamespace(**d), include_tf=False):
                w.write_message(topic, msg, rm.to_nanoseconds(snap.time))
            try:
                sim.step(spp)
            except SimulationError as exc:
                print(f'  {path.name}: stopped at t = {sim.time:.2f} s: {exc}', flush=True)
                break
    return path


def ballast_rover(tmp, extra_kg=BALLAST):
    """El-Dorado II with ``extra_kg`` more on its payload plate (the shipped rover
    file and URDF, payload mass and inertia scaled): the test-bed practice of
    repeating a drawbar-pull sweep at another wheel load."""
    import re

    from terrasim_ros.core.rover import load_rover
    cfg = Path(load_rover('el_dorado_ii').source).parent
    ydoc = (cfg / 'el_dorado_ii.yaml').read_text()
    urdf = (cfg / 'el_dorado_ii.urdf').read_text()
    head, rest = urdf.split('<link name="payload_link">', 1)
    m = float(re.search(r'<mass value="([0-9.]+)"/>', rest).group(1))
    f = (m + extra_kg) / m
    rest = re.sub(r'<mass value="[0-9.]+"/>', f'<mass value="{m + extra_kg}"/>', rest, count=1)
    rest = re.sub(r'<inertia ixx="([0-9.]+)" ixy="0" ixz="0" iyy="([0-9.]+)" iyz="0" '
                  r'izz="([0-9.]+)"/>',
                  lambda g: (f'<inertia ixx="{float(g.group(1)) * f:.7g}" ixy="0" ixz="0" '
                             f'iyy="{float(g.group(2)) * f:.7g}" iyz="0" '
                             f'izz="{float(g.group(3)) * f:.7g}"/>'), rest, count=1)
    (Path(tmp) / 'el_dorado_ii_ballast.urdf').write_text(head + '<link name="payload_link">'
                                                         + rest)
    ydoc = re.sub(r'^name: .*$', 'name: el_dorado_ii_ballast', ydoc, count=1, flags=re.M)
    ydoc = re.sub(r'^urdf: .*$', 'urdf: el_dorado_ii_ballast.urdf', ydoc, count=1, flags=re.M)
    (Path(tmp) / 'el_dorado_ii_ballast.yaml').write_text(ydoc)
    return load_rover(Path(tmp) / 'el_dorado_ii_ballast.yaml')


def moved_start(truth_path, tmp):
    import yaml

    from terrasim_ros.core.soil import load_soil
    truth = load_soil(truth_path)
    d = yaml.safe_load(Path(truth.source).read_text())
    ks = truth.k_phi + truth.k_c / 0.11
    d.pop('k_c', None)
    d.pop('k_phi', None)
    d.update(name=f'{truth.name}_start', K_s=0.7 * ks, n0=1.3 * truth.n0, n1=truth.n1 + 0.3,
             cohesion=2 * truth.cohesion + 200.0,
             friction_angle_deg=math.degrees(truth.friction_angle) - 5.0, k=1.8 * truth.k)
    p = Path(tmp) / f'{truth.name}_start.yaml'
    p.write_text(yaml.safe_dump(d))
    return load_soil(p)


def truth_values(soil, width):
    return {'K_s': soil.k_phi + soil.k_c / width, 'n0': soil.n0, 'n1': soil.n1,
            'cohesion': soil.cohesion, 'friction_angle_deg': math.degrees(soil.friction_angle),
            'k': soil.k}


def rel_err(est, true):
    return abs(est - true) / abs(true) if abs(true) > 1e-9 else abs(est - true)


def main():
    from terrasim_ros.analysis.identify import (Points, WheelGeometry, identify,
                                                points_from_bag, predict)
    from terrasim_ros.analysis.replay import replay_bag
    from terrasim_ros.core.rover import load_rover
    from terrasim_ros.core.soil import load_soil
    from terrasim_ros.core.terrain import terrain_from_spec
    rover = load_rover('el_dorado_ii')
    geom = WheelGeometry.from_rover(rover)
    rng = np.random.default_rng(2026)
    tmp = Path(tempfile.mkdtemp(prefix='terrasim_identify_'))
    t_start = time.perf_counter()
    max_err = 0.0
    n_identified = 0
    table = []
    results = {}
    try:
        for name in SOILS:
            soil = load_soil(name)
            truth = truth_values(soil, geom.width)
            start = moved_start(name, tmp)
            sets = {'drawbar pull': [], 'slope': []}
            flat = terrain_from_spec('flat')
            for f in FORCES:
                b = record(tmp / f'{name}_dp{int(f)}', rover, soil, flat, force=f, rng=rng)
                sets['drawbar pull'].append((b, 'flat'))
            heavy = ballast_rover(tmp)
            for f in BALLAST_FORCES:
                b = record(tmp / f'{name}_ballast_dp{int(f)}', heavy, soil, flat, force=f,
                           rng=rng)
                sets['drawbar pull'].append((b, 'flat'))
            for deg in SLOPES:
                b = record(tmp / f'{name}_slope{deg}', rover, soil,
                           terrain_from_spec(f'slope:{deg}'), rng=rng)
                sets['slope'].append((b, f'slope:{deg}'))
            parts = {lab: [p for p in (_steady(points_from_bag, b, t) for b, t in runs)
                           if p is not None] for lab, runs in sets.items()}
            parts['both'] = parts['drawbar pull'] + parts['slope']
            pts = {lab: Points.concat(ps) for lab, ps in parts.items() if ps}
            empty = Points.concat(parts['both'][:1]).subset(np.zeros(0, dtype=bool))
            pts = {lab: pts.get(lab, empty) for lab in parts}
            row = {}
            for label, p in pts.items():
                if len(p) > len(FIT):
                    row[label] = identify(p, geom, start, FIT, sigma_sinkage=SIGMA_Z)
            results[name] = (row, truth, start)
            both = row['both']
            print(f'\n{name}: {len(pts["both"])} steady points '
                  f'({len(pts["drawbar pull"])} drawbar pull, {len(pts["slope"])} slope; '
                  f'slip {np.min(pts["both"].slip):.3f} to {np.max(pts["both"].slip):.3f}, '
                  f'sinkage {1e3 * np.min(pts["both"].sinkage):.1f} to '
                  f'{1e3 * np.max(pts["both"].sinkage):.1f} mm)')
            print(f'  {"parameter":20s} {"truth":>11s} {"start":>11s} {"identified":>11s} '
                  f'{"std err":>9s} {"rel se":>7s} {"rel err":>8s} {"written":>11s} determined')
            for key in KEYS:
                det = key in both.fitted
                est = both.values[key]
                wr = both.written.get(key, both.initial[key])
                e = rel_err(est, truth[key]) if det else rel_err(wr, truth[key])
                if det:
                    max_err = max(max_err, e)
                    n_identified += 1
                se = both.se[key]
                print(f'  {key:20s} {truth[key]:11.5g} {both.initial[key]:11.5g} '
                      f'{format(est, "11.5g") if det else "-":>11s} '
                      f'{"-" if se is None else format(se, ".3g"):>9s} '
                      f'{both.rel_se[key]:7.3g} {e:8.3f} {wr:11.5g} {"yes" if det else "no"}')
            for note in both.notes:
                print(f'  note: {note}')
            # held out: fitted on the drawbar-pull set, predicting the slope set
            # (RMS at the measured sinkage; the truth soil gives the noise floor)
            if len(pts['slope']) and 'drawbar pull' in row:
                held = {lab: predict(pts['slope'], geom, s_) for lab, s_ in
                        (('fit', row['drawbar pull'].soil), ('truth', soil), ('start', start))}
                msg = []
                for q in ('F_DP', 'M_R'):
                    unit = 'N m' if q == 'M_R' else 'N'
                    vals = {lab: float(np.sqrt(np.mean((getattr(pts['slope'], q) - v[q]) ** 2)))
                            for lab, v in held.items()}
                    msg.append(f'{q} {vals["fit"]:.3g} {unit} (truth {vals["truth"]:.3g}, '
                               f'start {vals["start"]:.3g})')
                print('  held out (drawbar-pull fit predicting the slope set, RMS): '
                      + '; '.join(msg))
            table.append((name, {lab: set(r.fitted) for lab, r in row.items()}))
        print('\nidentifiability (parameters each experiment set determines; '
              '- = not determined)')
        print('| soil | set | ' + ' | '.join(KEYS) + ' |')
        print('|---|---|' + '---|' * len(KEYS))
        for name, sets in table:
            for lab, fitted in sets.items():
                print(f'| {name} | {lab} | ' + ' | '.join('yes' if k in fitted else '-'
                                                          for k in KEYS) + ' |')
        # replay: a rough-terrain drive of the first soil, nominal vs identified soil
        name = SOILS[0]
        row, truth, start = results[name]
        ident = tmp / 'identified.yaml'
        from terrasim_ros.analysis.identify import write_soil
        write_soil(row['both'], ident, data_desc='bench/identify.py simulated bags')
        rough = 'random:1'

        def drive(t):
            return (0.1, 0.15 * math.sin(0.5 * t))
        bag = record(tmp / 'rough', rover, load_soil(name), terrain_from_spec(rough), rng=rng,
                     duration=8.0, twist=drive, noise=False)
        reps = {}
        for label, s in (('nominal', start), ('identified', load_soil(ident))):
            reps[label] = replay_bag(bag, terrain=rough, soil=s, out_dir=None)
        # RMS position error over the span both replays cover (a replay that
        # fails, e.g. a wheel sinking to its radius in a too-soft soil, is shorter)
        span = min(len(r.position_error) for r in reps.values())
        errs = {}
        for label, r in reps.items():
            errs[label] = float(np.sqrt(np.mean(r.position_error[:span] ** 2)))
            print(f'replay {label} soil: RMS position error {errs[label]:.4f} m over the first '
                  f'{r.t[span - 1]:.2f} s; final {r.metrics["final_position_error"]:.4f} m '
                  f'after {r.metrics["distance_recorded"]:.3f} m'
                  + (f' (stopped: {r.error})' if r.error else ''))
        print(f'wall time {time.perf_counter() - t_start:.0f} s')
        if n_identified == 0:
            raise SystemExit('FAIL: no parameter was identified')
        ok_err = max_err <= 0.10
        ok_rep = errs['identified'] <= 0.5 * errs['nominal']
        print(f'targets: identifiable within 10 %: {"met" if ok_err else "NOT met"}; '
              f'replay error halved: {"met" if ok_rep else "NOT met"}')
        print(f'identify soils={len(SOILS)} max_rel_err_identifiable={max_err:.4f} '
              f'replay_err_nominal_m={errs["nominal"]:.4f} '
              f'replay_err_identified_m={errs["identified"]:.4f}')
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _steady(fn, bag, terrain):
    """Steady points after SETTLE s (the windows of points_from_bag start at t = 0);
    None (reported) for a run without any (e.g. a rover sliding back)."""
    from terrasim_ros.analysis.identify import IdentifyError
    try:
        return fn(bag, terrain=terrain, t_min=SETTLE)
    except IdentifyError as exc:
        print(f'  {bag.name}: {exc}', file=sys.stderr)
        return None


if __name__ == '__main__':
    main()
