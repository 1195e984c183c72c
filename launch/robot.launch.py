"""The robot graph: bridge on SocketCAN + CoP estimator + balance, composed or distributed.

    ros2 launch biped_balance robot.launch.py [channel:=can0] [mode:=composed|distributed]
        [record:=true|false] [bag_dir:=DIR] [namespace:=NS] [params_file:=YAML]
        [log_level:=info]

The CAN I/O boards answer on the SocketCAN interface `channel` (`can0` on the robot;
`vcan0` with `mock_hardware` as its own process for a dry run, docs/ros-launch.md). Bring
the interface up first (`ip link set can0 up type can bitrate 1000000 dbitrate 2000000 fd
on`). `mode:=composed` (default) runs the one `balance_suite` process (the 1 ms cycle by
direct calls, what the robot runs); `mode:=distributed` runs `hardware_bridge` |
`cop_estimator` | `balance` as three processes over the topics (slower).

Every process gets the package's parameter YAMLs (config/; the robot model and gains of
balance.yaml), then the bus, then `params_file`. The helpers are mock.launch.py's (same
directory); `graph(args, config_dir)` is the plain-data description the tests read.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path


def _mock_launch():
    path = Path(__file__).resolve().parent / 'mock.launch.py'
    spec = importlib.util.spec_from_file_location('biped_balance_mock_launch', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_shared = _mock_launch()

#: Launch arguments: name -> (default, choices or None, description); the ones both launch
#: files take are mock.launch.py's (its `scenario` is the mock's only).
ARGUMENTS: dict[str, tuple[str, list[str] | None, str]] = {
    'channel': ('can0', None, 'SocketCAN interface of the I/O boards (can0, vcan0, ...)'),
    **{k: v for k, v in _shared.ARGUMENTS.items() if k != 'scenario'},
    'mode': ('composed', ['composed', 'distributed'],
             'composed: one balance_suite process (default); distributed: '
             'hardware_bridge | cop_estimator | balance'),
}

#: The package parameter YAMLs (config/) each executable starts with, in order.
ROBOT_CONFIG_FILES: dict[str, list[str]] = {
    'balance_suite': ['balance_suite.yaml', 'cop_estimator.yaml', 'balance.yaml'],
    'hardware_bridge': [],
    'cop_estimator': ['cop_estimator.yaml'],
    'balance': ['balance.yaml'],
}


def graph(args: dict[str, str], config_dir: Path) -> list[dict]:
    """The processes to start for resolved launch arguments (plain data).

    Args:
        args: every name of ARGUMENTS -> its value (strings, as launch gives them).
        config_dir: the package's config directory (installed share or checkout).

    Returns:
        One dict per process (mock.launch.py's `processes`).

    Raises:
        ValueError: a value outside its choices, an empty channel or a bad
            distributed_timeout_s.
    """
    _shared.check_choices(ARGUMENTS, args)
    if not args['channel'].strip():
        msg = 'channel:= must name a SocketCAN interface (e.g. can0)'
        raise ValueError(msg)
    bus = {'mock': False, 'interface': 'socketcan', 'channel': args['channel'].strip()}
    if args['mode'] == 'composed':
        executables = [('balance_suite', {**bus, **_shared.record_dir(args)})]
    else:
        timeout = _shared.timeout_s(args)
        executables = [('hardware_bridge', {**bus, 'command_timeout_s': timeout,
                                            'command_publisher': _shared.commander(args)}),
                       ('cop_estimator', {}), ('balance', {'max_input_age_s': timeout})]
    return _shared.processes(executables, ROBOT_CONFIG_FILES, args, config_dir)


def generate_launch_description():
    """The robot graph in the chosen mode."""
    return _shared.launch_description(ARGUMENTS, graph,
                                      'biped_balance robot graph on SocketCAN {channel}')
