"""The robot graph: bridge on SocketCAN + CoP estimator + balance, composed or distributed.

    ros2 launch biped_balance robot.launch.py [channel:=can0] [mode:=composed|distributed]
        [record:=true|false] [bag_dir:=DIR] [namespace:=NS] [params_file:=YAML]
        [log_level:=info]

The CAN I/O boards answer on the SocketCAN interface `channel` (`can0` on the robot;
`vcan0` with `mock_hardware` as its own process for a dry run, docs/ros-launch.md). Bring
the interface up first (`ip link set can0 up type can bitrate 1000000 dbitrate 2000000 fd
on`). `mode:=composed` runs the one `balance_suite` process (the 1 ms cycle by direct
calls, what the robot runs); `mode:=distributed` runs `hardware_bridge` | `cop_estimator` |
`balance` as three processes over the topics (slower; docs/ros-launch.md).

`graph(args)` is the plain-data description (no launch import) the tests read.
"""

from __future__ import annotations

import os
import time

PACKAGE = 'biped_balance'

#: Launch arguments: name -> (default, choices or None, description).
ARGUMENTS: dict[str, tuple[str, list[str] | None, str]] = {
    'channel': ('can0', None, 'SocketCAN interface of the I/O boards (can0, vcan0, ...)'),
    'mode': ('composed', ['composed', 'distributed'],
             'composed: one balance_suite process (default); distributed: '
             'hardware_bridge | cop_estimator | balance'),
    'record': ('false', ['true', 'false'],
               'record a rosbag2 MCAP bag in-process (balance_suite, composed mode)'),
    'bag_dir': ('', None, "bag directory when record:=true ('' = "
                          'biped_balance_<date>-<time> in the current directory)'),
    'namespace': ('', None, "ROS namespace of the whole graph ('' = none)"),
    'params_file': ('', None, 'extra parameter YAML given to every process after the defaults'),
    'log_level': ('info', ['debug', 'info', 'warn', 'error', 'fatal'],
                  'ROS log level of every process'),
}


def graph(args: dict[str, str]) -> list[dict]:
    """The processes to start for resolved launch arguments (plain data).

    Args:
        args: every name of ARGUMENTS -> its value (strings, as launch gives them).

    Returns:
        One dict per process: `executable`, `parameters` (a list of dicts and YAML paths,
        in order), `ros_arguments`.

    Raises:
        ValueError: a value outside its choices, or an empty channel.
    """
    for name, (_, choices, _) in ARGUMENTS.items():
        if choices is not None and args[name] not in choices:
            msg = f'{name}:={args[name]!r} is not one of {choices}'
            raise ValueError(msg)
    if not args['channel'].strip():
        msg = 'channel:= must name a SocketCAN interface (e.g. can0)'
        raise ValueError(msg)
    extra = [args['params_file']] if args['params_file'] else []
    ros_arguments = ['--log-level', args['log_level']]
    bus = {'mock': False, 'interface': 'socketcan', 'channel': args['channel']}
    if args['mode'] == 'composed':
        suite = {**bus, **record_dir(args)}
        processes = [('balance_suite', suite)]
    else:
        processes = [('hardware_bridge', bus), ('cop_estimator', {}), ('balance', {})]
    return [{'executable': exe, 'parameters': [params, *extra] if params else extra,
             'ros_arguments': list(ros_arguments)} for exe, params in processes]


def record_dir(args: dict[str, str]) -> dict[str, str]:
    """{'record_dir': absolute bag directory} when record:=true, else {}.

    The default name is `ros2 bag record`'s pattern with the package name:
    biped_balance_YYYY_MM_DD-HH_MM_SS in the current directory.
    """
    if args['record'] != 'true':
        return {}
    name = args['bag_dir'] or time.strftime('biped_balance_%Y_%m_%d-%H_%M_%S')
    return {'record_dir': os.path.abspath(name)}


def _launch_graph(context):
    from launch.actions import GroupAction, LogInfo
    from launch_ros.actions import Node, PushROSNamespace

    args = {name: context.launch_configurations[name] for name in ARGUMENTS}
    processes = graph(args)
    actions = [PushROSNamespace(args['namespace'])] if args['namespace'] else []
    actions += [Node(package=PACKAGE, executable=p['executable'], parameters=p['parameters'],
                     ros_arguments=p['ros_arguments'], output='screen', emulate_tty=True)
                for p in processes]
    note = (f"biped_balance robot graph on SocketCAN {args['channel']}: mode {args['mode']}, "
            f"processes {' | '.join(p['executable'] for p in processes)}")
    return [LogInfo(msg=note), GroupAction(actions)]


def generate_launch_description():
    """The robot graph in the chosen mode."""
    from launch.actions import DeclareLaunchArgument, OpaqueFunction

    from launch import LaunchDescription

    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, choices=choices,
                                description=text)
          for name, (default, choices, text) in ARGUMENTS.items()),
        OpaqueFunction(function=_launch_graph),
    ])
