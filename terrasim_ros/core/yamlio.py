"""The one YAML loader of every terrasim file (scenario, rover, soil, DEM sidecar).

:func:`load_yaml` is ``yaml.safe_load`` with two changes, so that every file
kind reads the same way:

- **duplicate mapping keys are an error** (:class:`DuplicateKeyError`, a
  ``yaml.YAMLError``) whose one-line message gives the key and both lines;
- **floats are read as YAML 1.2 (and ROS 2 parameter files) read them**:
  ``1.0e12``, ``1e-3``, ``1E6``, ``.5``, ``-2.``, ``+1.5e+3`` are floats
  (PyYAML's YAML 1.1 resolver needs a dot *and* a signed exponent, so it reads
  ``1.0e12`` and ``1e-3`` as strings); ``.inf``, ``-.inf``, ``.nan`` stay
  floats (the loaders reject non-finite values themselves).  Integers stay
  integers.

:func:`one_line` turns a ``yaml.YAMLError`` into a single line (``line L,
column C: problem``) for error messages.
"""
from __future__ import annotations

import re

import yaml

__all__ = ['DuplicateKeyError', 'StrictLoader', 'load_yaml', 'one_line']

_FLOAT = re.compile(r'''^(?:
     [-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |[-+]?\.[0-9][0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$''', re.X)


class DuplicateKeyError(yaml.constructor.ConstructorError):
    """A mapping holds the same key twice."""


class StrictLoader(yaml.SafeLoader):
    """SafeLoader rejecting duplicate keys, with the YAML 1.2 float resolver."""


# Replace the YAML 1.1 float resolver (copy the table so SafeLoader is untouched).
StrictLoader.yaml_implicit_resolvers = {
    first: [(tag, rx) for tag, rx in resolvers if tag != 'tag:yaml.org,2002:float']
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
StrictLoader.add_implicit_resolver('tag:yaml.org,2002:float', _FLOAT,
                                   list('-+0123456789.'))


def _construct_mapping(loader, node, deep=False):
    seen = {}
    for key_node, _ in node.value:
        if key_node.tag == 'tag:yaml.org,2002:merge':     # '<<' merges may be overridden
            continue
        key = loader.construct_object(key_node, deep=deep)
        try:
            first = seen.get(key)
        except TypeError:          # unhashable key: SafeLoader reports it
            first = None
        if first is not None:
            raise DuplicateKeyError(
                None, None, f'duplicate key {key!r} on line {key_node.start_mark.line + 1} '
                            f'(first on line {first})', key_node.start_mark)
        try:
            seen[key] = key_node.start_mark.line + 1
        except TypeError:
            pass
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def load_yaml(stream):
    """Parse one YAML document (str, bytes or file) with :class:`StrictLoader`."""
    return yaml.load(stream, Loader=StrictLoader)  # noqa: S506 - a SafeLoader subclass


def one_line(exc: BaseException) -> str:
    """A ``yaml.YAMLError`` (or any error) as one line: ``line L, column C: problem``."""
    if isinstance(exc, DuplicateKeyError):
        return str(exc.problem)
    mark = getattr(exc, 'problem_mark', None)
    problem = getattr(exc, 'problem', None)
    if problem:
        where = f'line {mark.line + 1}, column {mark.column + 1}: ' if mark is not None else ''
        context = getattr(exc, 'context', None)
        text = f'{where}{problem}' + (f' ({context})' if context else '')
    else:
        text = str(exc)
    return ' '.join(text.split())
