"""Streaming rosbag2 reader (MCAP or sqlite3) through ``rosbags``, tolerant of damage.

``open_bag(path)`` returns a :class:`Bag`: its topics (name -> type), message
count, start/end time, and :meth:`Bag.messages` (an iterator of
``(topic, t_ns, msg)`` in log-time order, messages decoded by rosbags with the
definitions stored in the bag, falling back to the ROS 2 Jazzy typestore).

Damage handling (one ``warnings.warn`` per bag, :class:`BagDamageWarning`):

* an MCAP file without footer/summary (the recorder was killed) cannot be
  opened by rosbags' indexed reader; it is read with ``mcap``'s non-seeking
  reader for the record framing (messages are still decoded by rosbags),
  up to the last complete record;
* a bag directory without ``metadata.yaml`` (killed recorder, either
  storage): the storage file is read directly (MCAP as above; sqlite3 through
  rosbags' reader on a metadata file rebuilt in a temporary directory from the
  database's own ``topics`` table);
* an error while iterating (truncated chunk, CRC mismatch, malformed sqlite
  page) ends the stream at the damage.

Memory: messages are decoded one at a time; nothing is retained.
"""
from __future__ import annotations

import os
import shutil
import sqlite3
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

__all__ = ['Bag', 'BagReadError', 'BagDamageWarning', 'open_bag', 'typestore']


class BagReadError(ValueError):
    """A bag cannot be opened at all (names the path and the reason)."""


class BagDamageWarning(UserWarning):
    """A bag is damaged or incomplete; it is read up to the damage."""


def typestore():
    """The rosbags ROS 2 Jazzy typestore (fallback for types without definitions)."""
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def _storage_files(path: Path) -> list[Path]:
    if path.is_file():
        return [path]
    return sorted([p for p in path.iterdir() if p.suffix in ('.mcap', '.db3')])


@dataclass
class Bag:
    """An opened bag.  ``topics`` maps topic -> type name (``pkg/msg/Type``);
    ``counts`` topic -> message count (None where unknown: a damaged bag);
    ``start_ns``/``end_ns`` (None where unknown); ``path``; ``damaged`` (str
    reason or '')."""

    path: Path
    topics: dict
    counts: dict
    start_ns: int | None
    end_ns: int | None
    damaged: str = ''
    #: True once a stream ended at a read error (its last stamp may be torn)
    stream_error: bool = False
    _kind: str = 'rosbags'
    _files: list = field(default_factory=list)
    _tmp: str | None = None
    _warned: bool = False
    _reader: object = None

    @property
    def message_count(self) -> int | None:
        if any(v is None for v in self.counts.values()):
            return None
        return int(sum(self.counts.values()))

    def count(self, topics) -> int | None:
        """Messages on ``topics`` (None when not known in advance)."""
        vals = [self.counts.get(t) for t in topics if t in self.topics]
        return None if any(v is None for v in vals) else int(sum(vals))

    def warn(self, reason: str) -> None:
        """Emit the bag's single damage warning (later calls only record the reason)."""
        if not self.damaged:
            self.damaged = reason
        if not self._warned:
            self._warned = True
            warnings.warn(f'bag {self.path}: {reason}; read up to the damage',
                          BagDamageWarning, stacklevel=3)

    # --------------------------------------------------------------- iteration
    def messages(self, topics=None) -> Iterator[tuple[str, int, object]]:
        """Decoded ``(topic, t_ns, msg)`` of ``topics`` (all if None), log-time order."""
        wanted = set(self.topics) if topics is None else {t for t in topics if t in self.topics}
        if self._kind == 'mcap-raw':
            yield from self._mcap_raw(wanted)
        else:
            yield from self._rosbags(wanted)

    def _rosbags(self, wanted):
        reader = self._reader
        n = 0
        last = None
        try:
            conns = [c for c in reader.connections if c.topic in wanted]
            deser = reader.deserialize
            for conn, t_ns, raw in reader.messages(connections=conns):
                msg = deser(raw, conn.msgtype)
                n += 1
                last = t_ns
                yield conn.topic, int(t_ns), msg
        except GeneratorExit:
            raise
        except Exception as exc:  # noqa: BLE001 - any decoding/storage error is damage
            where = f'after {n} messages (t = {last * 1e-9:.3f} s)' if last is not None else \
                'before the first message'
            self.stream_error = True
            self.warn(f'read error {where}: {type(exc).__name__}: {exc}')

    def _mcap_raw(self, wanted):
        from mcap.reader import NonSeekingReader
        store = typestore()
        known = set(store.fielddefs)
        n = 0
        last = None
        for file in self._files:
            try:
                with open(file, 'rb') as f:
                    reader = NonSeekingReader(f, validate_crcs=True)
                    for schema, channel, message in _iter_raw(reader):
                        if channel.topic not in wanted:
                            continue
                        typ = schema.name if schema is not None else self.topics[channel.topic]
                        if typ not in known and schema is not None and schema.data:
                            store.register(_types_of(schema.name, schema.data.decode()))
                            known = set(store.fielddefs)
                        msg = store.deserialize_cdr(message.data, typ)
                        n += 1
                        last = message.log_time
                        yield channel.topic, int(message.log_time), msg
            except GeneratorExit:
                raise
            except Exception as exc:  # noqa: BLE001
                where = f'after {n} messages (t = {last * 1e-9:.3f} s)' if last is not None \
                    else 'before the first message'
                self.stream_error = True
                self.warn(f'{file.name} is truncated or damaged {where}: '
                          f'{type(exc).__name__}: {exc}')
                return

    def close(self) -> None:
        if self._reader is not None:
            try:
                self._reader.close()
            except Exception:  # noqa: BLE001
                pass
            self._reader = None
        if self._tmp:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _iter_raw(reader):
    for schema, channel, message in reader.iter_messages(log_time_order=False):
        yield schema, channel, message


def _types_of(name: str, text: str) -> dict:
    """rosbags type dict of a ros2msg definition (main type + dependencies)."""
    from rosbags.typesys import get_types_from_msg
    sep = '=' * 80 + '\n'
    parts = text.split(sep)
    types = dict(get_types_from_msg(parts[0], name))
    for part in parts[1:]:
        head, _, body = part.partition('\n')
        if head.startswith('MSG: '):
            sub = head[5:].strip()
            if '/msg/' not in sub:
                pkg, _, typ = sub.partition('/')
                sub = f'{pkg}/msg/{typ}'
            types.update(get_types_from_msg(body, sub))
    return types


def open_bag(path) -> Bag:
    """Open a rosbag2 bag directory (or a bare ``.mcap``/``.db3`` file).

    Raises :class:`BagReadError` naming the path when nothing can be read
    (missing path, no storage file, not a bag).  A damaged bag opens; its
    damage is reported by one :class:`BagDamageWarning` (here, or when the
    stream reaches the damage).
    """
    p = Path(path).expanduser()
    if not p.exists():
        raise BagReadError(f'bag {p} does not exist')
    files = _storage_files(p)
    if not files:
        raise BagReadError(f'bag {p}: no .mcap or .db3 storage file in it')
    has_meta = p.is_dir() and (p / 'metadata.yaml').is_file()
    if has_meta or (p.is_file() and p.suffix == '.mcap'):
        try:
            return _open_rosbags(p, files)
        except BagReadError:
            raise
        except Exception as exc:  # noqa: BLE001 - fall back to the damaged-bag readers
            reason = f'{type(exc).__name__}: {exc}'
    else:
        reason = 'no metadata.yaml (recording did not end cleanly)'
    if all(f.suffix == '.mcap' for f in files):
        bag = _open_mcap_raw(p, files)
    elif all(f.suffix == '.db3' for f in files):
        bag = _open_sqlite_rebuilt(p, files)
    else:
        raise BagReadError(f'bag {p}: mixed storage files {[f.name for f in files]}')
    bag.warn(reason)
    return bag


def _open_rosbags(p: Path, files) -> Bag:
    """One AnyReader, kept open for the Bag's life (opening parses metadata and
    definitions: costly, so it is done once)."""
    from rosbags.highlevel import AnyReader
    reader = AnyReader([p], default_typestore=typestore())
    reader.open()
    try:
        topics = {c.topic: c.msgtype for c in reader.connections}
        counts: dict = {}
        for c in reader.connections:
            counts[c.topic] = counts.get(c.topic, 0) + int(c.msgcount)
        start = int(reader.start_time) if reader.message_count else None
        end = int(reader.end_time) if reader.message_count else None
    except Exception:
        reader.close()
        raise
    return Bag(path=p, topics=topics, counts=counts, start_ns=start, end_ns=end,
               _files=list(files), _reader=reader)


def _open_mcap_raw(p: Path, files) -> Bag:
    from mcap.reader import NonSeekingReader
    topics: dict = {}
    for file in files:
        try:
            with open(file, 'rb') as f:
                reader = NonSeekingReader(f, validate_crcs=False)
                for _schema, channel, _message in _iter_raw(reader):
                    if channel.topic not in topics:
                        topics[channel.topic] = _schema.name if _schema else ''
        except Exception:  # noqa: BLE001 - the damage; messages() reports it
            pass
    if not topics:
        raise BagReadError(f'bag {p}: no readable channel in {[f.name for f in files]}')
    return Bag(path=p, topics=topics, counts={t: None for t in topics}, start_ns=None,
               end_ns=None, _kind='mcap-raw', _files=list(files))


def _open_sqlite_rebuilt(p: Path, files) -> Bag:
    """A sqlite3 bag without metadata.yaml: rebuild one (from the db's topics
    table) in a temporary directory that links the database, and read that."""
    import yaml
    tmp = tempfile.mkdtemp(prefix='terrasim_bag_')
    try:
        topics_meta = []
        total = 0
        for file in files:
            con = sqlite3.connect(f'file:{file}?mode=ro', uri=True)
            try:
                rows = con.execute('SELECT id, name, type, serialization_format FROM topics'
                                   ).fetchall()
                for tid, name, typ, fmt in rows:
                    try:
                        (cnt,) = con.execute('SELECT COUNT(*) FROM messages WHERE topic_id = ?',
                                             (tid,)).fetchone()
                    except sqlite3.DatabaseError:
                        cnt = 0
                    total += cnt
                    topics_meta.append({'topic_metadata': {
                        'name': name, 'type': typ, 'serialization_format': fmt or 'cdr',
                        'offered_qos_profiles': [], 'type_description_hash': ''},
                        'message_count': int(cnt)})
            finally:
                con.close()
            os.symlink(os.path.abspath(file), os.path.join(tmp, file.name))
        meta = {'rosbag2_bagfile_information': {
            'version': 8, 'storage_identifier': 'sqlite3',
            'relative_file_paths': [f.name for f in files],
            'duration': {'nanoseconds': 0}, 'starting_time': {'nanoseconds_since_epoch': 0},
            'message_count': total, 'topics_with_message_count': topics_meta,
            'compression_format': '', 'compression_mode': '', 'files': [],
            'custom_data': {}, 'ros_distro': 'jazzy'}}
        Path(tmp, 'metadata.yaml').write_text(yaml.safe_dump(meta), encoding='utf-8')
        bag = _open_rosbags(Path(tmp), files)
    except Exception as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise BagReadError(f'bag {p}: cannot read its sqlite3 storage: {exc}') from None
    bag.path = p
    bag._tmp = tmp
    return bag
