"""Open a rosbag2 bag (MCAP or sqlite3) and read its raw messages; salvage bags cut short."""

from __future__ import annotations

import functools
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from biped_balance.recording.mcap import McapError, McapScan
from biped_balance.report.indexed import IndexedMcap, McapIndexError, TopicBatch

#: Storage files a rosbag2 directory may hold.
_STORAGE_SUFFIXES = ('.mcap', '.db3')


class BagError(ValueError):
    """A bag cannot be analysed: not a bag, unreadable, or lacking a needed topic."""


@dataclass
class Bag:
    """An opened bag: its topics, run metadata and a way to read its messages.

    Attributes:
        path: what the user named (a bag directory or a storage file).
        storage: 'mcap' or 'sqlite3'.
        reader: 'rosbags' (the bag opened cleanly) or 'mcap-scan' (salvaged by `McapScan`).
        topics: topic -> ROS type name ('sensor_msgs/msg/JointState').
        message_count: messages in the bag (None until a salvage scan has run).
        custom_data: metadata.yaml `custom_data` (the runner puts the run description there).
        starting_time_ns: first message time from the metadata (None if unknown).
        warnings: what was odd about the bag (printed and put in the report).
        truncated: the bag was cut short (no MCAP summary / footer); read to the cut.
        topic_counts: messages per topic (for a progress bar).
    """

    path: Path
    storage: str
    reader: str
    topics: dict[str, str]
    message_count: int | None
    custom_data: dict[str, str] = field(default_factory=dict)
    starting_time_ns: int | None = None
    warnings: list[str] = field(default_factory=list)
    truncated: bool = False
    topic_counts: dict[str, int] = field(default_factory=dict)
    _iterate: Callable[[set[str]], Iterator[tuple[str, str, int, bytes]]] | None = None
    _indexed: list[IndexedMcap] = field(default_factory=list)

    @property
    def indexed(self) -> bool:
        """Whole topics can be read as arrays (`batches`): clean, uncompressed MCAP files."""
        return bool(self._indexed)

    def batches(self, topics: set[str]) -> Iterator[TopicBatch]:
        """Yield the given topics' messages as arrays, topic by topic (only if `indexed`)."""
        for indexed in self._indexed:
            yield from indexed.batches(topics)

    def messages(self, topics: set[str]) -> Iterator[tuple[str, str, int, bytes]]:
        """Yield (topic, msgtype, log_time_ns, cdr_bytes) of the given topics, in bag order.

        Args:
            topics: the bag topic names to read ('/joint_states'); others are skipped
                without being deserialised.
        """
        assert self._iterate is not None
        return self._iterate(topics)


def _storage_files(directory: Path) -> list[Path]:
    files = [p for p in directory.iterdir() if p.is_file() and p.suffix in _STORAGE_SUFFIXES]

    def split_index(p: Path) -> tuple[int, str]:
        match = re.search(r'_(\d+)$', p.stem)
        return (int(match.group(1)) if match else 0, p.name)

    return sorted(files, key=split_index)


def open_bag(path: str | Path) -> Bag:
    """Open a bag directory (or a bare .mcap / .db3 file) for reading.

    A bag that rosbags opens is read through rosbags. A bag rosbags refuses (a recorder
    killed before it wrote the MCAP summary and footer, or no metadata.yaml) is salvaged:
    its MCAP files are scanned record by record up to the cut, with a warning.

    Args:
        path: the bag.

    Returns:
        The opened bag (read it with `Bag.messages`).

    Raises:
        BagError: the path does not exist, is not a bag, or no storage file can be read.
    """
    path = Path(path)
    if not path.exists():
        msg = f'{path}: no such bag (the path does not exist)'
        raise BagError(msg)
    if path.is_dir():
        files = _storage_files(path)
        has_metadata = (path / 'metadata.yaml').is_file()
        if not files:
            what = 'a metadata.yaml but ' if has_metadata else 'no metadata.yaml and '
            msg = f'{path} is not a rosbag2 bag: it holds {what}no .mcap or .db3 file'
            raise BagError(msg)
    elif path.suffix in _STORAGE_SUFFIXES:
        files, has_metadata = [path], False
    else:
        msg = f'{path} is not a bag: expected a rosbag2 directory or a .mcap / .db3 file'
        raise BagError(msg)
    try:
        return _open_rosbags(path)
    except Exception as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    mcaps = [f for f in files if f.suffix == '.mcap']
    if mcaps:
        return _open_scan(path, mcaps, reason, has_metadata)
    if path.is_dir() and len(files) == 1:           # a .db3 without its metadata.yaml
        try:
            bag = _open_rosbags(files[0])
        except Exception:
            pass
        else:
            bag.path = path
            bag.warnings.append(f'{path}: rosbags could not open the directory ({reason}); '
                                f'read {files[0].name} directly')
            return bag
    msg = f'{path}: cannot read the bag ({reason})'
    raise BagError(msg)


def _open_rosbags(path: Path) -> Bag:
    from rosbags.rosbag2 import Reader

    reader = Reader(path)
    reader.open()
    try:
        topics = {c.topic: c.msgtype for c in reader.connections}
        counts: dict[str, int] = {}
        for c in reader.connections:
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
        count = reader.message_count
        start = reader.start_time if count else None
        custom = getattr(reader.storage.metadata, 'custom', None) or {}
        storage = 'mcap' if path.suffix == '.mcap' else 'sqlite3' if path.suffix == '.db3' \
            else _dir_storage(path)
    finally:
        reader.close()

    def iterate(wanted: set[str]) -> Iterator[tuple[str, str, int, bytes]]:
        with Reader(path) as rd:
            conns = [c for c in rd.connections if c.topic in wanted]
            if not conns:
                return
            for conn, log_ns, raw in rd.messages(connections=conns):
                yield conn.topic, conn.msgtype, log_ns, raw

    return Bag(path=path, storage=storage, reader='rosbags', topics=topics,
               message_count=count, custom_data=dict(custom), starting_time_ns=start,
               topic_counts=counts, _iterate=iterate, _indexed=_indexed_files(path))


def _indexed_files(path: Path) -> list[IndexedMcap]:
    """The bag's MCAP files as `IndexedMcap`, or [] if any of them is not indexed so."""
    files = _storage_files(path) if path.is_dir() else [path]
    if not files or any(f.suffix != '.mcap' for f in files):
        return []
    try:
        return [IndexedMcap(f) for f in files]
    except (McapIndexError, OSError):
        return []


def _dir_storage(path: Path) -> str:
    try:
        meta = yaml.safe_load((path / 'metadata.yaml').read_text())
        return str(meta['rosbag2_bagfile_information']['storage_identifier'])
    except Exception:
        files = _storage_files(path)
        return 'mcap' if files and files[0].suffix == '.mcap' else 'sqlite3'


def _custom_from_metadata_text(text: str) -> dict[str, str]:
    try:
        meta = yaml.safe_load(text)
        # metadata.yaml wraps the fields; the MCAP metadata record holds them bare.
        meta = meta.get('rosbag2_bagfile_information', meta)
        custom = meta.get('custom_data') or {}
    except Exception:
        return {}
    return {str(k): str(v) for k, v in custom.items()}


def _open_scan(path: Path, mcaps: list[Path], reason: str, has_metadata: bool) -> Bag:
    scans = []
    for file in mcaps:
        try:
            scans.append(McapScan(file))
        except McapError as exc:
            msg = f'{path} is not a readable bag: {exc}'
            raise BagError(msg) from None
        except OSError as exc:
            msg = f'{path}: cannot read {exc.filename or file}: {exc.strerror or exc}'
            raise BagError(msg) from None
    custom: dict[str, str] = {}
    if has_metadata:
        custom = _custom_from_metadata_text((path / 'metadata.yaml').read_text())
    # The topics are only known once the scan has passed the channel records: scan them
    # once here (schemas and channels come before their messages) without keeping data.
    topics: dict[str, str] = {}
    count = 0
    counts: dict[str, int] = {}
    per_channel: dict[int, int] = {}
    truncated = False
    stops = []
    for scan in scans:
        for message in scan.messages():
            count += 1
            per_channel[message.channel_id] = per_channel.get(message.channel_id, 0) + 1
        for cid, n in per_channel.items():
            topic = scan.channels[cid].topic if cid in scan.channels else ''
            counts[topic] = counts.get(topic, 0) + n
        per_channel.clear()
        topics.update({c.topic: scan.msgtype(c.id) for c in scan.channels.values()})
        if 'rosbag2' in scan.metadata and not custom:
            custom = _custom_from_metadata_text(
                scan.metadata['rosbag2'].get('serialized_metadata', ''))
        if scan.truncated:
            truncated = True
            stops.append(f'{scan.path.name}: {scan.stop_reason}')
    bag = Bag(path=path, storage='mcap', reader='mcap-scan', topics=topics,
              message_count=count, custom_data=custom, truncated=truncated,
              topic_counts=counts)
    if truncated:
        bag.warnings.append(
            f'{path}: the bag was cut short (no MCAP summary/index: {"; ".join(stops)}); '
            f'read the {count} messages before the cut (rosbags: {reason})')
    else:
        bag.warnings.append(f'{path}: rosbags could not open it ({reason}); read its MCAP '
                            f'records directly ({count} messages)')

    def iterate(wanted: set[str]) -> Iterator[tuple[str, str, int, bytes]]:
        for file in mcaps:
            scan = McapScan(file)
            for message in scan.messages():
                channel = scan.channels.get(message.channel_id)
                if channel is not None and channel.topic in wanted:
                    yield channel.topic, scan.msgtype(channel.id), message.log_time_ns, \
                        message.data

    bag._iterate = iterate
    return bag


@functools.cache
def typestore() -> Any:
    """The ROS 2 Jazzy typestore (built once)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)
