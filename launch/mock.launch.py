"""The mock robot graph: mock hardware + bridge + CoP estimator + balance, composed or distributed.

    ros2 launch biped_balance mock.launch.py [mode:=composed|distributed] [scenario:=NAME]
        [record:=true|false] [bag_dir:=DIR] [namespace:=NS] [params_file:=YAML]
        [log_level:=info]

- `mode:=composed` (default): the one `balance_suite` process hosting the mock, bridge,
  estimator and balance nodes, the mock on a python-can `virtual` bus, the 1 ms cycle by
  direct calls (what the robot runs, with the mock in place of the boards).
- `mode:=distributed`: three processes closing the loop over the topics: `hardware_bridge`
  with the mock in its own process (a python-can `virtual` bus only joins buses of one
  process), `cop_estimator` and `balance`. The slower shape (docs/ros-launch.md).

`params_file` (ROS 2 parameter YAML, `node_name: ros__parameters: ...`) is given to every
process after the package defaults. `namespace` pushes a ROS namespace on the whole graph
(the topic names are relative; /diagnostics stays global).

`graph(args)` is the plain-data description (no launch import) the tests read.
"""

from __future__ import annotations

import os
import time

PACKAGE = 'biped_balance'

#: Launch arguments: name -> (default, choices or None, description).
ARGUMENTS: dict[str, tuple[str, list[str] | None, str]] = {
    'mode': ('composed', ['composed', 'distributed'],
             'composed: one balance_suite process (default); distributed: '
             'hardware_bridge (+mock in-process) | cop_estimator | balance'),
    'scenario': ('', None, "mock scenario, e.g. pilot-slope ('' = the mock's default: "
                           'standing on level ground)'),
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
        ValueError: a value outside its choices.
    """
    for name, (_, choices, _) in ARGUMENTS.items():
        if choices is not None and args[name] not in choices:
            msg = f'{name}:={args[name]!r} is not one of {choices}'
            raise ValueError(msg)
    extra = [args['params_file']] if args['params_file'] else []
    ros_arguments = ['--log-level', args['log_level']]
    scenario = {'scenario': args['scenario']} if args['scenario'] else {}
    if args['mode'] == 'composed':
        suite = {'mock': True, **scenario, **record_dir(args)}
        processes = [('balance_suite', suite)]
    else:
        processes = [('hardware_bridge', {'mock': True, **scenario}),
                     ('cop_estimator', {}), ('balance', {})]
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
    note = ['biped_balance mock graph: mode ', args['mode'], ', processes ',
            ' | '.join(p['executable'] for p in processes)]
    if args['mode'] == 'distributed' and args['record'] == 'true':
        note.append(' (record:=true ignored: the in-process recorder is balance_suite\'s; '
                    'use ros2 bag record)')
    return [LogInfo(msg=''.join(note)), GroupAction(actions)]


def generate_launch_description():
    """The mock graph in the chosen mode."""
    from launch.actions import DeclareLaunchArgument, OpaqueFunction

    from launch import LaunchDescription

    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, choices=choices,
                                description=text)
          for name, (default, choices, text) in ARGUMENTS.items()),
        OpaqueFunction(function=_launch_graph),
    ])
