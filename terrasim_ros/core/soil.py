"""Soil descriptions for the wheel-soil model (Ding et al. 2010, Sec. III).

A soil is an immutable :class:`Soil` loaded from ``config/soils/<name>.yaml``
(or any path) by :func:`load_soil`.  All values are SI after loading; the file
gives the friction angle in degrees.

Pressure-sinkage modulus
------------------------
The model uses ``sigma = K_s z^N`` with ``K_s = k_c / b + k_phi`` (Bekker),
``b`` the wheel width and ``N = n0 + n1 |s|`` the slip-dependent exponent.
A soil file gives EITHER ``K_s`` (as the paper does for Toyoura sand: it was
identified for one wheel, so it already contains ``k_c / b``) OR the Bekker
pair ``k_c`` and ``k_phi`` (as most published tables do); then ``K_s`` is
formed per wheel from the wheel's width at evaluation time.  A file with
``K_s`` is stored as ``k_c = 0``, ``k_phi = K_s``, so one formula serves both.

File fields (units; all required unless marked optional)
--------------------------------------------------------
``name`` (optional, str; defaults to the file stem), ``description`` (str),
``sources`` (non-empty list of str: where every number comes from),
``K_s`` [Pa/m^N]  XOR  ``k_c`` [Pa/m^(N-1)] and ``k_phi`` [Pa/m^N],
``n0``, ``n1`` [-] (``N = n0 + n1 |s|``),
``cohesion`` [Pa] (c >= 0), ``friction_angle_deg`` [deg] in (0, 90),
``k`` [m] shear deformation modulus (> 0), ``k_y`` [m] lateral shear
deformation modulus (> 0), ``density`` [kg/m^3] bulk density (> 0; used by
the bulldozing term), ``c_P1``, ``c_P2``, ``c_P3``, ``c_M`` [-] the paper's
correction coefficients (optional, default 0).

Validation (each raises :class:`SoilFileError` naming the file and field):
unknown keys; a missing required key; a non-number, non-finite or boolean
value; both or neither of ``K_s`` / (``k_c``, ``k_phi``); ``K_s <= 0``;
``k_c < 0``; ``k_phi < 0``; ``k_c = k_phi = 0``; ``n0 <= 0``;
``n0 + n1 <= 0`` (N must stay positive over |s| <= 1); ``cohesion < 0``;
friction angle outside (0, 90) deg; ``k <= 0``; ``k_y <= 0``;
``density <= 0``; ``1 + c_P1 - |c_P2| <= 0`` (the drawbar-pull factor
``1 + c_P1 + c_P2 s`` must stay positive over ``s in [-1, 1]``);
``|c_P3| >= 1`` or ``|c_M| >= 1`` (their factors ``1 + c (W_bar - F_N)/W_bar``
must stay positive; the load deviation is clipped to [-1, 1]).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import yaml

from terrasim_ros.core.yamlio import load_yaml, one_line

from terrasim_ros.paths import resolve_named

__all__ = ['Soil', 'SoilFileError', 'load_soil', 'soil_from_mapping']


class SoilFileError(ValueError):
    """A soil file is unreadable or a field is missing or invalid.

    The message names the file and the field.
    """


@dataclass(frozen=True)
class Soil:
    """Immutable soil parameters (SI units).

    Attributes:
        name: soil name.
        k_c: Bekker cohesive modulus [Pa/m^(N-1)] (0 when the file gave K_s).
        k_phi: Bekker frictional modulus [Pa/m^N] (K_s when the file gave K_s).
        n0, n1: sinkage exponent ``N = n0 + n1 |s|`` [-].
        cohesion: c [Pa].
        friction_angle: phi [rad].
        k: shear deformation modulus [m].
        k_y: lateral shear deformation modulus [m].
        density: bulk density rho [kg/m^3] (bulldozing uses rho * g).
        c_P1, c_P2, c_P3, c_M: correction coefficients of Eq. 16 [-].
        modulus_given: ``'K_s'`` or ``'bekker'``: which form the file used.
        description: free text.
        sources: where the numbers come from.
        source: the file the soil was loaded from (None if built in code).
    """

    name: str
    k_c: float
    k_phi: float
    n0: float
    n1: float
    cohesion: float
    friction_angle: float
    k: float
    k_y: float
    density: float
    c_P1: float = 0.0
    c_P2: float = 0.0
    c_P3: float = 0.0
    c_M: float = 0.0
    modulus_given: str = 'bekker'
    description: str = ''
    sources: tuple = ()
    source: Path | None = None

    def pressure_modulus(self, width):
        """``K_s = k_c / b + k_phi`` [Pa/m^N] for wheel width ``b`` [m] (scalar or array)."""
        if self.k_c == 0.0:
            return self.k_phi + 0.0 * width
        return self.k_c / width + self.k_phi


_REQUIRED = ('description', 'sources', 'n0', 'n1', 'cohesion', 'friction_angle_deg',
             'k', 'k_y', 'density')
_OPTIONAL = ('name', 'K_s', 'k_c', 'k_phi', 'c_P1', 'c_P2', 'c_P3', 'c_M')
_NUMERIC = ('K_s', 'k_c', 'k_phi', 'n0', 'n1', 'cohesion', 'friction_angle_deg', 'k', 'k_y',
            'density', 'c_P1', 'c_P2', 'c_P3', 'c_M')


def load_soil(name_or_path) -> Soil:
    """Load a soil by shipped name (``config/soils/<name>.yaml``) or YAML path.

    Raises FileNotFoundError for an unknown name or a missing file and
    :class:`SoilFileError` (a ValueError) for unreadable YAML or a bad field.
    """
    path = resolve_named('soils', name_or_path)
    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as exc:
        raise SoilFileError(f'soil file {path}: cannot read: {exc}') from exc
    try:
        data = load_yaml(text)
    except yaml.YAMLError as exc:
        raise SoilFileError(f'soil file {path}: invalid YAML: {one_line(exc)}') from None
    return soil_from_mapping(data, source=path)


def soil_from_mapping(data, *, source=None) -> Soil:
    """Validate a mapping with the soil-file fields and build a :class:`Soil`.

    ``source`` (a path or label) is used in error messages and stored.
    """
    where = f'soil file {source}' if source is not None else 'soil mapping'

    def fail(field, problem):
        raise SoilFileError(f'{where}: field {field!r}: {problem}')

    if not isinstance(data, dict):
        raise SoilFileError(f'{where}: top level must be a mapping of fields, '
                            f'got {type(data).__name__}')
    unknown = sorted(str(key) for key in data if key not in _REQUIRED + _OPTIONAL)
    if unknown:
        fail(unknown[0], f'unknown key (allowed: {", ".join(sorted(_REQUIRED + _OPTIONAL))})')
    for key in _REQUIRED:
        if key not in data:
            fail(key, 'missing')
    values = {}
    for key in _NUMERIC:
        if key not in data:
            continue
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            fail(key, f'must be a number, got {value!r}')
        value = float(value)
        if not math.isfinite(value):
            fail(key, f'must be finite, got {value!r}')
        values[key] = value

    if not isinstance(data['description'], str):
        fail('description', 'must be a string')
    sources = data['sources']
    if (not isinstance(sources, list) or not sources
            or not all(isinstance(item, str) and item.strip() for item in sources)):
        fail('sources', 'must be a non-empty list of non-empty strings')
    name = data.get('name', Path(str(source)).stem if source is not None else 'soil')
    if not isinstance(name, str) or not name:
        fail('name', 'must be a non-empty string')

    has_ks = 'K_s' in values
    has_bekker = ('k_c' in values, 'k_phi' in values)
    if has_ks and any(has_bekker):
        fail('K_s', 'give either K_s or the pair k_c, k_phi, not both')
    if has_ks:
        if values['K_s'] <= 0:
            fail('K_s', f'must be > 0 Pa/m^N, got {values["K_s"]}')
        k_c, k_phi, given = 0.0, values['K_s'], 'K_s'
    else:
        if not all(has_bekker):
            fail('k_c' if not has_bekker[0] else 'k_phi',
                 'missing (give K_s, or both k_c and k_phi)')
        k_c, k_phi, given = values['k_c'], values['k_phi'], 'bekker'
        if k_c < 0:
            fail('k_c', f'must be >= 0, got {k_c}')
        if k_phi < 0:
            fail('k_phi', f'must be >= 0, got {k_phi}')
        if k_c == 0 and k_phi == 0:
            fail('k_phi', 'k_c and k_phi are both zero: the soil would carry no load')

    if values['n0'] <= 0:
        fail('n0', f'must be > 0, got {values["n0"]}')
    if values['n0'] + values['n1'] <= 0:
        fail('n1', f'n0 + n1 must be > 0 (N = n0 + n1 |s| for |s| <= 1), '
                   f'got n0 + n1 = {values["n0"] + values["n1"]}')
    if values['cohesion'] < 0:
        fail('cohesion', f'must be >= 0 Pa, got {values["cohesion"]}')
    if not 0.0 < values['friction_angle_deg'] < 90.0:
        fail('friction_angle_deg', f'must be in (0, 90) degrees, got {values["friction_angle_deg"]}')
    for key, unit in (('k', 'm'), ('k_y', 'm'), ('density', 'kg/m^3')):
        if values[key] <= 0:
            fail(key, f'must be > 0 {unit}, got {values[key]}')
    c_P1 = values.get('c_P1', 0.0)
    c_P2 = values.get('c_P2', 0.0)
    c_P3 = values.get('c_P3', 0.0)
    c_M = values.get('c_M', 0.0)
    if 1.0 + c_P1 - abs(c_P2) <= 0:
        fail('c_P2', f'1 + c_P1 + c_P2 s must stay > 0 for s in [-1, 1] '
                     f'(needs 1 + c_P1 - |c_P2| > 0, got {1.0 + c_P1 - abs(c_P2)})')
    if abs(c_P3) >= 1:
        fail('c_P3', f'|c_P3| must be < 1, got {c_P3}')
    if abs(c_M) >= 1:
        fail('c_M', f'|c_M| must be < 1, got {c_M}')

    return Soil(
        name=name, k_c=k_c, k_phi=k_phi, n0=values['n0'], n1=values['n1'],
        cohesion=values['cohesion'], friction_angle=math.radians(values['friction_angle_deg']),
        k=values['k'], k_y=values['k_y'], density=values['density'],
        c_P1=c_P1, c_P2=c_P2, c_P3=c_P3, c_M=c_M, modulus_given=given,
        description=data['description'], sources=tuple(sources),
        source=Path(source) if source is not None else None)
