"""Decoding a bag's messages into a `RunSeries`: in bulk where the layout allows, else singly."""

from __future__ import annotations

import json
import math
from array import array
from collections.abc import Callable
from typing import Any

import numpy as np

from biped_balance.report.bagio import Bag
from biped_balance.report.cdr import (
    JointStateRows,
    decode_joint_state_rows,
    decode_stamped,
    decode_stamped_rows,
    header_stamps_rows,
)
from biped_balance.report.gaps import sequence_gaps, stamp_gaps
from biped_balance.report.run_series import RUN_INFO_KEYS, RunSeries, run_info_value
from biped_common.joints import JOINT_NAMES
from biped_common.messages import (
    TOPIC_BY_NAME,
    TOPICS,
    bag_topic_name,
    read_diagnostics,
    read_float64_multi_array,
    read_joint_state,
    read_json_string,
    read_point,
    read_vector3,
    read_wrench,
)

#: Topics the report reads when present (others are skipped without being deserialised).
READ_TOPICS: tuple[str, ...] = (
    'joint_states', 'cop', 'joint_commands', 'left_foot/wrench', 'right_foot/wrench',
    'balance/state', 'run_info', '/diagnostics', 'mock/truth/ground', 'mock/truth/push',
    'balance/margin',
)


#: Fixed-layout topics read in bulk (biped_balance.report.cdr), then checked per message
#: only when their layout is not uniform.
BULK_TOPICS: tuple[str, ...] = ('cop', 'left_foot/wrench', 'right_foot/wrench',
                                'mock/truth/ground', 'mock/truth/push')


#: Types whose messages start with a std_msgs/Header (their stamps are the samples').
STAMPED_TYPES: frozenset[str] = frozenset({
    'sensor_msgs/msg/JointState', 'geometry_msgs/msg/PointStamped',
    'geometry_msgs/msg/Vector3Stamped', 'geometry_msgs/msg/WrenchStamped'})


def topics_read(bag: Bag, namespace: str) -> set[str]:
    """The bag topics `series_of_bag` reads.

    The report's, and on an indexed bag the other 1 kHz topics of the table too (for
    their stamps: the recording's integrity).
    """
    wanted = [s.name for s in TOPICS if s.name in READ_TOPICS
              or (bag.indexed and s.rate_hz >= 1000.0)]
    return {n for n in (bag_topic_name(r, namespace) for r in wanted) if n in bag.topics}


def read_indexed(bag: Bag, by_topic: dict[str, str], names: dict[str, str],
                  acc: SeriesAccumulator, out: RunSeries, deserialize: Callable[[bytes, str], Any],
                  progress: Callable[[int], None] | None) -> None:
    """Fill `acc` from an indexed bag: whole topics as arrays, the rest message by message.

    The 1 kHz topics the report does not plot are read too, for their stamps only (the
    recording's integrity: gaps in a topic's stamps).
    """
    rated = {names[s.name]: s.name for s in TOPICS if s.rate_hz >= 1000.0}
    count = 0
    for batch in bag.batches(topics_read(bag, out.namespace)):
        n = batch.log_ns.size
        count += n
        if progress is not None:
            progress(n)
        if batch.topic in rated and batch.sequence is not None:
            acc.sequences.setdefault(rated[batch.topic], []).append(
                (batch.log_ns, batch.sequence))
        rel = by_topic.get(batch.topic)
        rows = batch.fixed
        if rel is None:                     # read for its stamps only
            stamps = header_stamps_rows(rows) if rows is not None and \
                batch.msgtype in STAMPED_TYPES else None
            acc.stamps.setdefault(rated[batch.topic], []).append(
                stamps if stamps is not None else batch.log_ns * 1e-9)
            continue
        if rows is not None and rel in BULK_TOPICS:
            decoded = decode_stamped_rows(rows, batch.msgtype)
            if decoded is not None:
                acc.bulk[rel].append(np.column_stack(decoded))
                continue
        if rows is not None and rel in ('joint_states', 'joint_commands'):
            joints = decode_joint_state_rows(rows)
            if joints is not None:
                acc.add_joint_rows(rel, joints)
                continue
        if rows is not None and rel == 'balance/margin' and \
                acc.add_margin_rows(rows, batch.log_ns, batch.msgtype, deserialize):
            continue
        raws = batch.raws if rows is None else [r.tobytes() for r in rows]
        for raw, log_ns in zip(raws, batch.log_ns.tolist(), strict=True):
            acc.decode(rel, batch.msgtype, raw, log_ns, out, deserialize)
    out.message_count = bag.message_count if bag.message_count is not None else count


def _rows(batches: list[np.ndarray], first: int, last: int | None,
          others: list[tuple[float, ...]] | np.ndarray) -> np.ndarray:
    """Rows (t, v[first], ..., v[last]) of bulk batches (t, v0, v1, ...) + per-message rows.

    `last` None: v[first] only.
    """
    stop = (last if last is not None else first) + 2
    parts = [b[:, [0, *range(first + 1, stop)]] for b in batches]
    width = parts[0].shape[1]
    if len(others):
        parts.append(np.asarray(others, dtype=float).reshape(-1, width))
    return np.concatenate(parts)


class SeriesAccumulator:
    """Per-topic lists filled message by message, turned into arrays at the end."""

    def __init__(self) -> None:
        self.bad = 0
        self.joint_t: list[float] = []
        self.joint_pos = array('d')                 # 6 values per message, JOINT_NAMES order
        self.joint_eff = array('d')
        self.cmd_t: list[float] = []
        self.cmd_eff = array('d')
        # rows (t, values...) per message, or one array per topic from the bulk decoder
        self.cop: list[tuple[float, float, float]] | np.ndarray = []
        self.foot: dict[str, list[tuple[float, float]] | np.ndarray] = {'left': [],
                                                                         'right': []}
        self.ground: list[tuple[float, float, float]] | np.ndarray = []
        self.push: list[tuple[float, float, float, float]] | np.ndarray = []
        self.states: list[tuple[float, str, str]] = []
        self.margin: list[tuple[float, ...]] = []
        self.margin_labels: tuple[str, ...] = ()
        #: (t, values...) arrays of balance/margin decoded in bulk (`add_margin_rows`).
        self.margin_rows: list[np.ndarray] = []
        self.run_info: dict[str, Any] | None = None
        self.diag_count = 0
        self.diag_worst = -1
        self.diag_faults: list[str] = []
        self.diag_state: tuple[float, str, str] | None = None
        self._index: dict[tuple[str, ...], list[int]] = {}
        #: Raw messages of the fixed-layout topics, decoded in bulk at the end.
        self.raw: dict[str, list[bytes]] = {rel: [] for rel in BULK_TOPICS}
        self.bulk: dict[str, list[np.ndarray]] = {rel: [] for rel in BULK_TOPICS}
        #: Stamps (s) of the 1 kHz topics read for the recording's integrity only.
        self.stamps: dict[str, list[np.ndarray]] = {}
        #: (log_ns, MCAP sequence) arrays of the 1 kHz topics (indexed bags).
        self.sequences: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
        #: (stamp_s, position, effort) arrays of bulk-decoded JointState topics.
        self.joint_rows: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {
            'joint_states': [], 'joint_commands': []}

    def add_joint_rows(self, rel: str, rows: JointStateRows) -> None:
        """JointState messages decoded at once (`decode_joint_state_rows`)."""
        cols = self._columns(rows.names)
        n = rows.stamp_s.size

        def pick(values: np.ndarray) -> np.ndarray:
            out = np.full((n, len(cols)), math.nan)
            for j, c in enumerate(cols):
                if 0 <= c < values.shape[1]:
                    out[:, j] = values[:, c]
            return out

        effort = pick(rows.effort)
        self.joint_rows[rel].append((rows.stamp_s, pick(rows.position), effort))

    def add_margin_rows(self, rows: np.ndarray, log_ns: np.ndarray, msgtype: str,
                        deserialize: Callable[[bytes, str], Any]) -> bool:
        """balance/margin messages of one length decoded at once; False: not this layout.

        The first message is deserialised; when its 8 values are its last 64 bytes and every
        row has the same bytes before them (the layout: labels, dimension, count), the values
        of all rows are read from those bytes as float64 (as `read_float64_multi_array`).
        """
        width = rows.shape[1]
        if not rows.shape[0] or width < 68:
            return False
        try:
            labels, values = read_float64_multi_array(deserialize(rows[0].tobytes(), msgtype))
        except Exception:
            return False
        head = width - 64
        if len(values) != 8 or not np.array_equal(rows[:, :head], np.broadcast_to(rows[0, :head],
                                                                     (rows.shape[0], head))):
            return False
        data = np.ascontiguousarray(rows[:, head:]).view('<f8')
        if not np.array_equal(data[0], np.asarray(values), equal_nan=True):
            return False
        self.margin_labels = labels
        self.margin_rows.append(np.column_stack([log_ns * 1e-9, data]))
        return True

    def decode(self, rel: str, msgtype: str, raw: bytes, log_ns: int, out: RunSeries,
               deserialize: Callable[[bytes, str], Any]) -> None:
        """Deserialise one message and add it (a message that cannot be decoded is counted)."""
        try:
            msg = deserialize(raw, msgtype)
        except Exception as exc:
            self.bad += 1
            if self.bad == 1:
                out.warnings.append(f'{out.path}: a {rel} message cannot be decoded '
                                    f'({exc}); skipped')
            return
        self.add(rel, msg, log_ns, out)

    def flush_raw(self, rel: str, out: RunSeries, deserialize: Callable[[bytes, str], Any]
                  ) -> None:
        """Decode the pending raw messages of a fixed-layout topic (in bulk if uniform)."""
        raws = self.raw[rel]
        if not raws:
            return
        msgtype = TOPIC_BY_NAME[rel].msgtype
        decoded = decode_stamped(raws, msgtype)
        if decoded is not None:
            t, v = decoded
            self.bulk[rel].append(np.column_stack([t, v]))
        else:
            for raw in raws:
                self.decode(rel, msgtype, raw, 0, out, deserialize)
        raws.clear()

    def _columns(self, names: tuple[str, ...]) -> list[int]:
        cols = self._index.get(names)
        if cols is None:
            cols = [names.index(j) if j in names else -1 for j in JOINT_NAMES]
            self._index[names] = cols
        return cols

    @staticmethod
    def _pick(values: tuple[float, ...], cols: list[int]) -> list[float]:
        n = len(values)
        return [values[c] if 0 <= c < n else math.nan for c in cols]

    def add(self, rel: str, msg: Any, log_ns: int, out: RunSeries) -> None:
        """Add one deserialised message of topic `rel` (logged at `log_ns`) to `out`."""
        if rel in ('joint_states', 'joint_commands'):
            fields = read_joint_state(msg)
            cols = self._columns(fields.name)
            if rel == 'joint_states':
                self.joint_t.append(fields.stamp_s)
                self.joint_pos.extend(self._pick(fields.position, cols))
                self.joint_eff.extend(self._pick(fields.effort, cols))
            else:
                self.cmd_t.append(fields.stamp_s)
                self.cmd_eff.extend(self._pick(fields.effort, cols))
        elif rel == 'cop':
            t, _, (x, y, _) = read_point(msg)
            self.cop.append((t, x, y))
        elif rel in ('left_foot/wrench', 'right_foot/wrench'):
            t, _, force, _ = read_wrench(msg)
            self.foot[rel.split('_', 1)[0]].append((t, force[2]))
        elif rel == 'mock/truth/ground':
            t, _, (roll, pitch, _) = read_vector3(msg)
            self.ground.append((t, roll, pitch))
        elif rel == 'mock/truth/push':
            t, _, (fx, fy, fz) = read_vector3(msg)
            self.push.append((t, fx, fy, fz))
        elif rel == 'balance/state':
            self._state(msg, log_ns, out)
        elif rel == 'balance/margin':
            labels, values = read_float64_multi_array(msg)
            if len(values) == 8:
                self.margin_labels = labels
                self.margin.append((log_ns * 1e-9, *values))
        elif rel == 'run_info':
            if self.run_info is None:
                try:
                    info = read_json_string(msg)
                except ValueError as exc:
                    out.warnings.append(f'{out.path}: run_info is not JSON ({exc})')
                    return
                self.run_info = info if isinstance(info, dict) else {'value': info}
        elif rel == '/diagnostics':
            t_diag, statuses = read_diagnostics(msg)
            self.diag_count += 1
            for s in statuses:
                values = dict(s.values)
                if 'state' in values:
                    self.diag_state = (t_diag, values['state'], values.get('reason', ''))
                self.diag_worst = max(self.diag_worst, s.level)
                if s.level > 0 and len(self.diag_faults) < 20:
                    text = f'{s.name}: {s.message}'
                    if text not in self.diag_faults:
                        self.diag_faults.append(text)

    def _state(self, msg: Any, log_ns: int, out: RunSeries) -> None:
        try:
            data = read_json_string(msg)
            state = str(data['state'])
        except (ValueError, KeyError, TypeError) as exc:
            out.warnings.append(f'{out.path}: a balance/state message is not '
                                f'{{"state", "reason", "t"}} JSON ({exc}); skipped')
            return
        t = data.get('t')
        t_s = float(t) if isinstance(t, (int, float)) and math.isfinite(t) else log_ns * 1e-9
        self.states.append((t_s, state, str(data.get('reason', ''))))

    def _merge_bulk(self) -> None:
        """Join the bulk-decoded batches (rows t, values...) with the per-message rows."""
        for rel, batches in self.bulk.items():
            if not batches:
                continue
            if rel == 'cop':
                self.cop = _rows(batches, 0, 1, self.cop)
            elif rel.endswith('/wrench'):
                foot = rel.split('_', 1)[0]
                self.foot[foot] = _rows(batches, 2, None, self.foot[foot])  # Fz
            elif rel == 'mock/truth/ground':
                self.ground = _rows(batches, 0, 1, self.ground)
            elif rel == 'mock/truth/push':
                self.push = _rows(batches, 0, 2, self.push)

    def _joints(self, rel: str, t: list[float], pos: array, eff: array
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, position (n, 6), effort (n, 6)) of a JointState topic: per message + bulk."""
        ts = [np.asarray(t, dtype=float)]
        n = ts[0].size
        ps = [np.asarray(pos, dtype=float).reshape(-1, 6) if len(pos) else np.full((n, 6),
                                                                                     math.nan)]
        es = [np.asarray(eff, dtype=float).reshape(-1, 6)]
        for bt, bp, be in self.joint_rows[rel]:
            ts.append(bt)
            ps.append(bp)
            es.append(be)
        return np.concatenate(ts), np.concatenate(ps), np.concatenate(es)

    def finish(self, out: RunSeries, bag: Bag) -> None:
        """Write what was accumulated into `out` as arrays, with the bag's warnings."""
        if self.bad > 1:
            out.warnings.append(f'{bag.path}: {self.bad} messages could not be decoded')
        self._merge_bulk()
        joint_t, joint_pos, joint_eff = self._joints('joint_states', self.joint_t,
                                                     self.joint_pos, self.joint_eff)
        cmd_t, _, cmd_eff = self._joints('joint_commands', self.cmd_t, array('d'),
                                         self.cmd_eff)
        cop = np.asarray(self.cop, dtype=float).reshape(-1, 3)
        firsts = [a[0] for a in (joint_t, cop[:, 0]) if a.size]
        # time from the run's start on every clock: the runner's simulated one starts at
        # 0 (no shift), balance_suite stamps time.monotonic() (1032 s ...), a recording of a
        # live graph epoch time
        origin = min(firsts) if firsts else 0.0
        out.time_origin_s = origin

        def order(t: np.ndarray) -> np.ndarray:
            return np.argsort(t, kind='stable')

        idx = order(joint_t)
        out.joint_t_s = joint_t[idx] - origin
        out.joint_position_rad = joint_pos[idx]
        out.joint_effort_nm = joint_eff[idx]
        idx = order(cop[:, 0])
        cop = cop[idx]
        out.cop_t_s, out.cop_x_m, out.cop_y_m = cop[:, 0] - origin, cop[:, 1], cop[:, 2]
        idx = order(cmd_t)
        out.command_t_s = cmd_t[idx] - origin
        out.command_effort_nm = cmd_eff[idx]
        for foot, rows in self.foot.items():
            arr = np.asarray(rows, dtype=float).reshape(-1, 2)
            arr = arr[order(arr[:, 0])]
            if arr.size:
                out.foot_t_s[foot] = arr[:, 0] - origin
                out.foot_force_z_n[foot] = arr[:, 1]
        margin = np.concatenate([np.asarray(self.margin, dtype=float).reshape(-1, 9),
                                 *self.margin_rows])
        margin = margin[order(margin[:, 0])]
        out.margin_t_s = margin[:, 0] - origin
        out.margin = margin[:, 1:]
        out.margin_labels = self.margin_labels
        ground = np.asarray(self.ground, dtype=float).reshape(-1, 3)
        ground = ground[order(ground[:, 0])]
        out.ground_t_s = ground[:, 0] - origin
        out.ground_roll_rad, out.ground_pitch_rad = ground[:, 1], ground[:, 2]
        push = np.asarray(self.push, dtype=float).reshape(-1, 4)
        push = push[order(push[:, 0])]
        out.push_t_s, out.push_n = push[:, 0] - origin, push[:, 1:]
        out.states = sorted(((t - origin, s, r) for t, s, r in self.states),
                            key=lambda x: x[0])
        out.diagnostics_count = self.diag_count
        out.diagnostics_worst = self.diag_worst
        out.diagnostics_faults = self.diag_faults
        if self.diag_state is not None:
            t_d, st, reason = self.diag_state
            out.diagnostics_state = (t_d - origin, st, reason)
        if self.run_info is not None:
            out.run_info, out.run_info_source = self.run_info, 'topic'
        elif (key := next((k for k in RUN_INFO_KEYS if k in bag.custom_data), None)):
            try:
                info = json.loads(bag.custom_data[key])
                out.run_info = info if isinstance(info, dict) else {'value': info}
                out.run_info_source = 'metadata'
            except json.JSONDecodeError as exc:
                out.warnings.append(f'{bag.path}: metadata run_info is not JSON ({exc})')
        rate = run_info_value(out.run_info, 'publish_rate_hz')
        period = 1.0 / float(rate) if isinstance(rate, (int, float)) and rate > 0 else None
        stamped = {'joint_states': joint_t, 'joint_commands': cmd_t, 'cop': cop[:, 0],
                   'mock/truth/ground': ground[:, 0], 'mock/truth/push': push[:, 0]}
        for foot, rows in self.foot.items():
            stamped[f'{foot}_foot/wrench'] = np.asarray(rows, dtype=float).reshape(-1, 2)[:, 0]
        for rel, parts in self.stamps.items():
            stamped[rel] = np.concatenate(parts)
        out.integrity = {}
        for rel, s in sorted(stamped.items()):
            if s.size <= 1:
                continue
            gaps = stamp_gaps(np.sort(s), period)
            parts = self.sequences.get(rel)
            if parts:
                gaps |= sequence_gaps(np.concatenate([p[0] for p in parts]) * 1e-9,
                                      np.concatenate([p[1] for p in parts]), period)
            else:
                gaps['sequenced'] = 0.0
            out.integrity[rel] = gaps
