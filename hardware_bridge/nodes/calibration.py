"""The load-cell calibration's parameters, file and status, shared by the bridge's faces.

Both faces of the bridge (the `hardware_bridge` node of the distributed mode, the composed
suite's `hardware_bridge` node) declare the same parameters and services:

- `calibration_file` (read-only): the calibration YAML loaded at start ('' = none: the
  bridge file's gains and offsets). A missing or malformed file stops the start with the
  reason; the file is left as it is.
- `calibration_save_file` (read-only): where each new calibration (a tare, a scale
  calibration) is written, atomically ('' = `calibration_file`; both '' = not saved).
- `calibration.known_mass_kg`, `calibration.cop_known`, `calibration.known_cop_m`,
  `calibration.stance_samples`, `calibration.sole_y_m`: what `~/calibrate_scale` uses.
- `~/calibrate_scale` (std_srvs/Trigger): average one still stance with the known mass
  (torque off) and solve the gains from the stances so far; `~/clear_calibration_stances`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rclpy.node import Node

from biped_common.nodes.parameters import declare
from hardware_bridge.calibration.calfile import (
    LoadCellCalibrationRecord,
    read_calibration_file,
    write_calibration_file,
)


def declare_calibration(node: Node) -> dict[str, Any]:
    """Declare the calibration parameters; return the read-only ones' values."""
    declare(node, 'calibration.known_mass_kg', 0.0, 'the total mass standing on the cells for '
            '~/calibrate_scale (0 = not given: refused)', 'kg', 0.0, 1000.0)
    declare(node, 'calibration.cop_known', True, 'the stance\'s CoP is known '
            '(calibration.known_cop_m); false: unknown (several stances needed)')
    node.declare_parameter('calibration.known_cop_m', [0.0, 0.0], _describe(
        "the stance's CoP (x, y) in base_footprint, m (the robot upright on flat ground: "
        'the support centre, [0, 0])'))
    declare(node, 'calibration.stance_samples', 1000, 'samples averaged per stance', '', 1,
            1_000_000)
    declare(node, 'calibration.sole_y_m', 0.075, '|y| of each sole centre in base_footprint '
            '(the cell positions of the solve; the composed suite uses the estimator\'s)', 'm',
            0.0, 1.0)
    return {
        'file': declare(node, 'calibration_file', '', "load-cell calibration YAML loaded at "
                        "start ('' = the bridge file's gains and offsets)", read_only=True),
        'save_file': declare(node, 'calibration_save_file', '', "where each new calibration "
                             "is written, atomically ('' = calibration_file)", read_only=True),
    }


def _describe(text: str) -> Any:
    from rcl_interfaces.msg import ParameterDescriptor

    return ParameterDescriptor(description=text)


def load_calibration(path: str, cell_names: Sequence[str]) -> LoadCellCalibrationRecord | None:
    """The record of `calibration_file` (None for '').

    Raises:
        CalibrationFileError: missing, malformed or other cells (the message names the file).
    """
    if not path:
        return None
    return read_calibration_file(path, cell_names)


def stance_request(node: Node) -> tuple[dict[str, Any] | None, str]:
    """The `calibrate_scale` arguments of the node's parameters, or ('', why not)."""
    mass = float(node.get_parameter('calibration.known_mass_kg').value)
    if not mass > 0.0:
        return None, ('set calibration.known_mass_kg to the mass standing on the cells first '
                      '(ros2 param set ... calibration.known_mass_kg 4.12)')
    cop = None
    if node.get_parameter('calibration.cop_known').value:
        value = [float(v) for v in node.get_parameter('calibration.known_cop_m').value]
        if len(value) != 2 or not all(math.isfinite(v) for v in value):
            return None, f'calibration.known_cop_m must be two finite numbers [x, y], got {value}'
        cop = (value[0], value[1])
    samples = int(node.get_parameter('calibration.stance_samples').value)
    return {'mass_kg': mass, 'cop_in_base_m': cop, 'n_samples': samples}, ''


class CalibrationSaver:
    """Writes each new calibration (a revision not seen yet) to the save file, atomically.

    Args:
        path: the file ('' = not saved).
        revision: the revision already on file (the one loaded at start).
        log: a logger (info / error).
    """

    def __init__(self, path: str, revision: int, log: Any) -> None:
        self.path = path
        self.revision = revision
        self.log = log
        self.last_error = ''
        self.saved = 0

    def update(self, revision: int, record: LoadCellCalibrationRecord) -> bool:
        """Save `record` if `revision` is new; True when written."""
        if revision == self.revision:
            return False
        self.revision = revision
        if not self.path:
            self.log.info(f'new load-cell calibration ({record.method}, {record.date_utc}); '
                          'not saved: calibration_save_file and calibration_file are empty')
            return False
        try:
            write_calibration_file(self.path, record)
        except OSError as exc:
            self.last_error = f'{type(exc).__name__}: {exc}'
            self.log.error(f'load-cell calibration not saved to {self.path}: {self.last_error}'
                           ' (the old file is unchanged)')
            return False
        self.saved += 1
        self.last_error = ''
        self.log.info(f'load-cell calibration ({record.method}, {record.date_utc}) written to '
                      f'{Path(self.path).resolve()}')
        return True


def calibration_values(record: LoadCellCalibrationRecord, revision: int, status: str,
                       stances: int, saver: CalibrationSaver | None = None
                       ) -> tuple[tuple[str, Any], ...]:
    """The /diagnostics key-values of the calibration in use."""
    out: list[tuple[str, Any]] = [
        ('calibration_date_utc', record.date_utc or '(configured)'),
        ('calibration_method', record.method), ('calibration_revision', revision),
        ('calibration_newtons_per_count', ', '.join(f'{g:.6g}' for g in
                                                    record.newtons_per_count)),
        ('calibration_offset_counts', ', '.join(f'{o:.1f}' for o in record.offset_counts)),
        ('calibration_status', status), ('calibration_stances_kept', stances)]
    if saver is not None:
        out += [('calibration_file', saver.path), ('calibration_save_error', saver.last_error)]
    return tuple(out)
