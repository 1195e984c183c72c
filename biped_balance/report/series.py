"""Time series of one bag: joints, CoP, torques, foot forces, ground, supervisor state."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from biped_balance.report.accumulate import (
    READ_TOPICS,
    SeriesAccumulator,
    read_indexed,
    topics_read,
)
from biped_balance.report.bagio import Bag, BagError, open_bag, typestore
from biped_balance.report.gaps import SEQUENCE_MODULO, sequence_gaps, stamp_gaps
from biped_balance.report.run_series import (
    RUN_INFO_KEYS,
    SCENARIO_KEYS,
    RunSeries,
    run_info_value,
    scenario_of,
)
from biped_common.messages import (
    TOPICS,
    bag_topic_name,
)

#: What the report imports from here (the reading lives in `accumulate`, the run in
#: `run_series`, the integrity checks in `gaps`).
__all__ = [
    'BULK_BATCH', 'EPOCH_CLOCK_S', 'READ_TOPICS', 'REQUIRED_TOPICS', 'RUN_INFO_KEYS',
    'SCENARIO_KEYS', 'SEQUENCE_MODULO', 'RunSeries', 'check_topics', 'find_namespace',
    'load_series', 'run_info_value', 'scenario_of', 'sequence_gaps', 'series_of_bag',
    'stamp_gaps', 'topics_read',
]

#: Topics the report cannot do without (relative names of the table).
REQUIRED_TOPICS: tuple[str, ...] = ('joint_states', 'cop')


#: Fixed-layout messages decoded per batch of this many (bounds the raw bytes held).
BULK_BATCH = 50_000

#: Stamps at or above this are wall-clock (epoch) times: the bag's date (`runs`), and
#: run-description times that large are taken as stamps on the bag's clock.
EPOCH_CLOCK_S = 1e8


def find_namespace(topics: dict[str, str], preferred: str | None = None) -> str:
    """Return the namespace under which a bag holds the table's relative topics.

    Args:
        topics: bag topic -> type.
        preferred: a namespace the user chose (None: the one matching most topics).

    Returns:
        The namespace without slashes ('' for the root).
    """
    if preferred is not None:
        return preferred.strip('/')
    best, best_hits = '', -1
    candidates = {''}
    for topic in topics:
        for spec in TOPICS:
            if not spec.name.startswith('/') and topic.endswith('/' + spec.name):
                candidates.add(topic[:-len(spec.name) - 1].strip('/'))
    for ns in sorted(candidates):
        hits = sum(1 for spec in TOPICS
                   if topics.get(bag_topic_name(spec.name, ns)) == spec.msgtype)
        if hits > best_hits:
            best, best_hits = ns, hits
    return best


def load_series(path: str | Path, *, namespace: str | None = None, name: str = '',
                progress: Callable[[int], None] | None = None) -> RunSeries:
    """Read one bag into a `RunSeries`.

    Args:
        path: the bag directory (or a .mcap / .db3 file).
        namespace: graph namespace of its topics (None: found from the topics).
        name: label for the report (default: the bag's name).
        progress: called with the count of messages read since the last call.

    Returns:
        The series.

    Raises:
        BagError: not a bag, unreadable, or lacking a required topic (named with the bag).
    """
    bag = open_bag(path)
    return series_of_bag(bag, namespace=namespace, name=name, progress=progress)


def check_topics(bag: Bag, namespace: str) -> None:
    """Check a bag holds the required topics, and the table's types on those it has.

    Raises:
        BagError: naming the bag and the missing (or mistyped) topic.
    """
    for rel in REQUIRED_TOPICS:
        name = bag_topic_name(rel, namespace)
        if name not in bag.topics:
            where = f' (namespace {namespace!r})' if namespace else ''
            cut = ' (it was cut short before any such message)' if bag.truncated else ''
            msg = f'{bag.path}: the bag has no topic {name}{where}, which the report needs{cut}'
            raise BagError(msg)
    for spec in TOPICS:
        name = bag_topic_name(spec.name, namespace)
        got = bag.topics.get(name)
        if got is not None and got != spec.msgtype and spec.name in READ_TOPICS:
            msg = f'{bag.path}: topic {name} has type {got}, expected {spec.msgtype}'
            raise BagError(msg)


def series_of_bag(bag: Bag, *, namespace: str | None = None, name: str = '',
                  progress: Callable[[int], None] | None = None) -> RunSeries:
    """Extract the series of an opened bag (see `load_series`)."""
    ns = find_namespace(bag.topics, namespace)
    names = {spec.name: bag_topic_name(spec.name, ns) for spec in TOPICS}
    check_topics(bag, ns)
    out = RunSeries(path=bag.path, name=name or bag.path.name.removesuffix('.mcap'),
                    namespace=ns, topics=dict(bag.topics), warnings=list(bag.warnings),
                    truncated=bag.truncated, starting_time_ns=bag.starting_time_ns)
    by_topic = {names[r]: r for r in READ_TOPICS if names[r] in bag.topics}
    acc = SeriesAccumulator()
    ts = typestore()
    deserialize = ts.deserialize_cdr
    if bag.indexed:
        read_indexed(bag, by_topic, names, acc, out, deserialize, progress)
        acc.finish(out, bag)
        return out
    count = 0
    pending = 0
    for topic, msgtype, log_ns, raw in bag.messages(set(by_topic)):
        count += 1
        pending += 1
        if progress is not None and pending >= 5000:
            progress(pending)
            pending = 0
        rel = by_topic[topic]
        pending_raw = acc.raw.get(rel)
        if pending_raw is not None:
            pending_raw.append(raw)
            if len(pending_raw) >= BULK_BATCH:
                acc.flush_raw(rel, out, deserialize)
            continue
        acc.decode(rel, msgtype, raw, log_ns, out, deserialize)
    if progress is not None and pending:
        progress(pending)
    out.message_count = bag.message_count if bag.message_count is not None else count
    for rel in acc.raw:
        acc.flush_raw(rel, out, deserialize)
    acc.finish(out, bag)
    return out


