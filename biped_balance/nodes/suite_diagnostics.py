"""The suite face's /diagnostics: the cycle's timing, every core's status, new calibrations."""

from __future__ import annotations

import time
from types import SimpleNamespace
from typing import Any

from balance_controller.nodes.balance_node import (
    supervisor_status,
)
from balance_controller.nodes.cop_estimator_node import (
    estimate_status,
)
from biped_balance.recording import (
    stamp_ns_of,
)
from biped_common.messages import (
    DiagnosticData,
    diagnostic_array,
    json_string,
)
from biped_common.nodes.health import level_of
from hardware_bridge.nodes.bridge_node import (
    bridge_status,
)
from hardware_bridge.nodes.calibration import (
    calibration_values,
)
from hardware_bridge.nodes.mock_node import mock_status


class SuiteDiagnostics:
    """What `BalanceSuite` reports on /diagnostics (a mixin: its state is the suite's)."""

    def _on_calibration(self, snap: dict[str, Any]) -> None:
        """A new calibration in the cycle: write it, publish (and bag) run_info again."""
        lc = snap['load_cells']
        ident = snap['supervisor']['identification']
        new_ident = bool(ident) and ident != self._identification_seen
        if self.saver is None or (lc['revision'] == self.saver.revision and not new_ident):
            return
        if new_ident:
            self._identification_seen = ident
            for plane, e in ident.items():
                self.get_logger().info(
                    f"identified in HOLD, {plane}: M g L {e['gravity_moment_nm']:.4g} +/- "
                    f"{e['gravity_moment_ci_nm']:.3g} N m, gravity lean "
                    f"{e['gravity_lean_rad']:.4g} rad (the slope + CoM offset), CoP offset "
                    f"{e['cop_offset_m'] * 1e3:.3g} mm, torque delay "
                    f"{e['torque_delay_s'] * 1e3:.3g} ms" + (f" ({e['reason']})"
                                                          if e['reason'] else ''))
        if lc['revision'] != self.saver.revision:
            self.saver.update(lc['revision'], lc['record'])
            self.get_logger().info(
                f"load-cell calibration: {lc['status'] or lc['record'].method}")
        info = self.run_info(snap)
        self.pubs['run_info'].publish(json_string(self.ros_types, info))
        if self.bag is not None:
            self._bag_queue.append(('run_info', json_string(self.bag_types, info),
                                    stamp_ns_of(time.monotonic())))

    def _watch_buses(self, snap: dict[str, Any]) -> None:
        d = snap['bridge']
        self.bus_watch.update(d.buses_up, d.last_error)

    def _publish_diagnostics(self) -> None:
        if self.link is None:
            return
        snap = self.link.snapshot()
        now = time.monotonic()
        statuses = self._statuses(snap)
        if not isinstance(snap, str):
            self._watch_buses(snap)
            self._on_calibration(snap)
        self.diagnostics.publish(now, statuses)
        if self.bag is not None:  # the reader thread owns the bag: hand it over
            self._bag_queue.append(('/diagnostics', diagnostic_array(self.bag_types, now,
                                                                    statuses),
                                    stamp_ns_of(now)))

    def _statuses(self, snap: dict[str, Any] | str) -> list[DiagnosticData]:
        """Every status: the cycle's timing from the records, the cores' from the snapshot."""
        lost = self.process.reader.lost if self.process.reader is not None else 0
        timing = self.window.values(self.granted, lost)
        values = (*timing,
                  ('cycle_pid', self.cycle_pid),
                  ('dac_write', 'same cycle (bus read -> D/A write of its command)'),
                  ('publish_errors', self.publish_errors),
                  ('publishes_skipped_behind', self.publishes_skipped_behind),
                  ('last_publish_error', self.last_publish_error),
                  ('outside_joint_commands_ignored', self.outside_commands),
                  ('publish_rate_hz', self.rate.rate_hz),
                  ('executor', self.get_parameter('executor').value))
        ns = self.get_fully_qualified_name()
        error = self.link.error if self.link is not None else None
        faults = ((f'cycle stopped: {error}',) if error is not None
                  else (f'cycle process not answering: {snap}',) if isinstance(snap, str)
                  else ())
        warn = ('face records lost',) if lost > self._lost_reported else ()
        self._lost_reported = lost
        out = [DiagnosticData(f'{ns}: cycle', level_of(faults, warn),
                              faults[0] if faults else ('ok' if not warn else warn[0]),
                              values=values)]
        if isinstance(snap, str):
            return out
        bridge = SimpleNamespace(diagnostics=lambda: snap['bridge'], config=self.bridge_config)
        sup = snap['supervisor']
        lc = snap['load_cells']
        out += [bridge_status(f'{self.bridge_node.get_fully_qualified_name()}: bridge',
                              bridge, snap['out'], calibration_values(
                                  lc['record'], lc['revision'], lc['status'], lc['stances'],
                                  self.saver)),
                estimate_status(f'{self.cop_node.get_fully_qualified_name()}: cop', snap['est']),
                supervisor_status(f'{self.balance_node.get_fully_qualified_name()}: balance',
                                  SimpleNamespace(**sup), snap['cmd'])]
        ident = sup['identification']
        if ident:
            vals: list[tuple[str, Any]] = [('gravity_model', sup['config'].gravity_model)]
            for plane, e in ident.items():
                vals += [(f'{plane}_{k}', v) for k, v in e.items()]
            vals += [(f'{p}_gravity_moment_nm_used', g)
                     for p, g in sup['identified_gravity_moment_nm'].items()]
            unidentified = [f"{p}: {e['reason']}" for p, e in ident.items() if e['reason']]
            out.append(DiagnosticData(
                f'{self.balance_node.get_fully_qualified_name()}: identification',
                level_of((), tuple(unidentified) if sup['config'].gravity_model == 'identified'
                         else ()),
                unidentified[0] if unidentified else 'identified', values=tuple(vals)))
        if snap['mock'] is not None and self.mock_node is not None:
            m = snap['mock']
            out.append(mock_status(f'{self.mock_node.get_fully_qualified_name()}: mock',
                                   SimpleNamespace(stats=m['stats'], time_s=m['time_s'],
                                                   config=SimpleNamespace(faults=m['faults']))))
        return out
