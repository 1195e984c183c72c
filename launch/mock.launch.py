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

Each process gets the package's parameter YAMLs (config/), then the launch's own values,
then `params_file`. The package's YAMLs are keyed `/**/<node>:` and apply in any
namespace as shipped; under a `namespace` the plain node keys of `params_file`
(`balance:`) are handed over as `/**/balance:` so they still apply (rcl matches a plain key
only outside a namespace).

`graph(args, config_dir)` is the plain-data description (no launch import) that the tests
and bench/ros_loop.py read; robot.launch.py reuses this file's helpers.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

PACKAGE = 'biped_balance'

#: Launch arguments: name -> (default, choices or None, description).
ARGUMENTS: dict[str, tuple[str, list[str] | None, str]] = {
    'mode': ('composed', ['composed', 'distributed'],
             'composed: one balance_suite process (default); distributed: '
             'hardware_bridge (+mock in-process) | cop_estimator | balance'),
    'scenario': ('', None, 'composed mode: the scenario the mock plays (pilot-slope, '
                           "gc-vs-nogc, frontal-slope, push, ...; '' = the suite's default, "
                           'pilot-slope)'),
    'record': ('false', ['true', 'false'],
               'record a rosbag2 MCAP bag in-process (balance_suite, composed mode)'),
    'bag_dir': ('', None, 'record:=true: the directory the suite writes its bag in (named '
                          "<scenario>-<date>-<time>; '' = the current directory)"),
    'namespace': ('', None, "ROS namespace of the whole graph ('' = none)"),
    'params_file': ('', None, 'extra parameter YAML given to every process after the defaults'),
    'log_level': ('info', ['debug', 'info', 'warn', 'error', 'fatal'],
                  'ROS log level of every process'),
    'distributed_timeout_s': (
        '0.05', None, "distributed mode: the bridge's command timeout and the balance "
        "node's max input age, s (each crosses a DDS hop; the robot YAML's 0.005 s "
        'latches a fault within the first second)'),
}

#: The package parameter YAMLs (config/) each executable starts with, in order. The
#: composed mock suite takes balance_suite.yaml for the cycle thread's real-time settings
#: (the launch's mock / scenario / record_dir come after it and win); its robot model and
#: gains come from the mock's scenario, not balance.yaml.
MOCK_CONFIG_FILES: dict[str, list[str]] = {
    'balance_suite': ['balance_suite.yaml'],  # the cycle thread's real-time settings
    'hardware_bridge': [],
    'cop_estimator': ['cop_estimator.yaml'],
    'balance': ['balance.yaml'],
}


def check_choices(arguments: dict, args: dict[str, str]) -> None:
    """Raise ValueError naming the first argument outside its choices."""
    for name, (_, choices, _) in arguments.items():
        if choices is not None and args[name] not in choices:
            msg = f'{name}:={args[name]!r} is not one of {choices}'
            raise ValueError(msg)


def record_dir(args: dict[str, str]) -> dict[str, str]:
    """{'record_dir': absolute directory} when record:=true, else {}.

    The suite writes its bag in a new `<scenario>-<date>-<time>` directory inside
    record_dir; bag_dir '' is the directory `ros2 launch` was started in.
    """
    if args['record'] != 'true':
        return {}
    return {'record_dir': os.path.abspath(args['bag_dir'] or '.')}


def timeout_s(args: dict[str, str]) -> float:
    """The distributed_timeout_s argument as a number (ValueError unless 0 < t <= 1 s)."""
    try:
        value = float(args['distributed_timeout_s'])
    except ValueError:
        value = float('nan')
    if not 0.0 < value <= 1.0:
        msg = (f"distributed_timeout_s:={args['distributed_timeout_s']!r} must be a number "
               'of seconds in (0, 1]')
        raise ValueError(msg)
    return value


def commander(args: dict[str, str]) -> str:
    """The fully qualified name of the graph's balance node: the one node that commands.

    The bridge refuses joint_commands from any other publisher (its read-only parameter
    `command_publisher`); the balance node runs in the launch's `namespace`.
    """
    ns = args['namespace'].strip('/')
    return f'/{ns}/balance' if ns else '/balance'


def processes(executables: list[tuple[str, dict]], files: dict[str, list[str]],
              args: dict[str, str], config_dir: Path) -> list[dict]:
    """The process dicts of (executable, launch parameters) pairs.

    Returns:
        One dict per process: `executable`, `parameters` (the package YAMLs of `files`,
        the launch's dict, the user's params_file: the order rcl applies them, the last
        wins), `ros_arguments`.
    """
    extra = [Path(args['params_file'])] if args['params_file'] else []
    return [{'executable': exe,
             'parameters': [*(config_dir / f for f in files[exe]), *([params] if params else []),
                            *extra],
             'ros_arguments': ['--log-level', args['log_level']]}
            for exe, params in executables]


def graph(args: dict[str, str], config_dir: Path) -> list[dict]:
    """The processes to start for resolved launch arguments (plain data).

    Args:
        args: every name of ARGUMENTS -> its value (strings, as launch gives them).
        config_dir: the package's config directory (installed share or checkout).

    Returns:
        See `processes`.

    Raises:
        ValueError: a value outside its choices, a bad distributed_timeout_s, or a
            scenario in distributed mode.
    """
    check_choices(ARGUMENTS, args)
    if args['mode'] == 'composed':
        scenario = {'scenario': args['scenario']} if args['scenario'] else {}
        executables = [('balance_suite', {'mock': True, **scenario, **record_dir(args)})]
    else:
        if args['scenario']:
            msg = (f"scenario:={args['scenario']} needs mode:=composed: the hardware_bridge "
                   'node hosts the mock of its mock_config_file only (no scenario parameter)')
            raise ValueError(msg)
        timeout = timeout_s(args)
        executables = [('hardware_bridge', {'mock': True, 'command_timeout_s': timeout,
                                            'command_publisher': commander(args)}),
                       ('cop_estimator', {}), ('balance', {'max_input_age_s': timeout})]
    return processes(executables, MOCK_CONFIG_FILES, args, config_dir)


def any_namespace(path: Path, out_dir: Path) -> Path:
    """A copy of a parameter YAML whose plain node keys (`balance:`) read `/**/balance:`.

    rcl applies a key `balance` to the node `/balance` only; `/**/balance` matches the
    node in any namespace. Keys already starting with '/' are kept.
    """
    import yaml

    data = yaml.safe_load(Path(path).read_text()) or {}
    if not isinstance(data, dict):
        msg = f'{path}: a parameter YAML maps node names to ros__parameters'
        raise ValueError(msg)
    rekeyed = {k if str(k).startswith('/') else f'/**/{k}': v for k, v in data.items()}
    out = Path(tempfile.mkstemp(prefix=f'{Path(path).stem}_', suffix='.yaml',
                                dir=out_dir)[1])
    out.write_text(yaml.safe_dump(rekeyed, sort_keys=False))
    return out


def namespaced(procs: list[dict], args: dict[str, str], out_dir: Path) -> list[dict]:
    """The processes with the user's `params_file` re-keyed for a `namespace` (plain data).

    The package's YAMLs are keyed `/**/<node>:` and go as they are; only `params_file`,
    whose keys the user wrote, is replaced by an `any_namespace` copy (in `out_dir`), and
    only when a namespace is pushed.
    """
    if not (args['namespace'] and args['params_file']):
        return procs
    user = Path(args['params_file'])
    copy = any_namespace(user, out_dir)
    return [{**p, 'parameters': [copy if x == user else x for x in p['parameters']]}
            for p in procs]


def exit_check(executable: str):
    """`on_exit` of one process: a death while the graph runs is the launch's failure.

    `ros2 launch` (LaunchService.run) exits 0 however its processes ended: its return code
    is 1 only when an exception escapes the launch's event loop. So a process that ends
    while the launch is not shutting down (no Ctrl-C, no Shutdown yet) raises here with a
    non-zero return code (a crash, SIGKILL = -9): the launch logs `Caught exception in
    launch`, shuts the other processes down and exits 1, which a supervisor such as
    systemd sees. A process that ends by itself with 0 shuts the launch down (exit 0): the
    graph is incomplete without it.
    """
    def on_exit(event, context):
        from launch.actions import Shutdown

        if context.is_shutdown:  # Ctrl-C / a Shutdown: its processes end as asked
            return None
        code = event.returncode
        if code != 0:
            how = f'signal {-code}' if code < 0 else f'code {code}'
            msg = (f'{executable} (pid {event.pid}) died with {how} while the graph ran: '
                   'the launch shuts down and exits 1')
            raise RuntimeError(msg)
        return Shutdown(reason=f'{executable} exited: the graph is incomplete without it')

    return on_exit


def launch_actions(context, arguments: dict, make_graph, title: str) -> list:
    """The launch actions of `make_graph(args, config_dir)` (used by both launch files).

    `title` is logged first, formatted with the arguments (`{channel}`).
    """
    from ament_index_python.packages import get_package_share_directory
    from launch.actions import GroupAction, LogInfo, RegisterEventHandler
    from launch.event_handlers import OnProcessExit
    from launch_ros.actions import Node, PushROSNamespace

    args = {name: context.launch_configurations[name] for name in arguments}
    config_dir = Path(get_package_share_directory(PACKAGE)) / 'config'
    procs = make_graph(args, config_dir)
    actions: list = []
    if args['namespace']:
        actions.append(PushROSNamespace(args['namespace']))
        if args['params_file']:
            procs = namespaced(procs, args,
                               Path(tempfile.mkdtemp(prefix='biped_balance_params_')))
    for p in procs:
        # no `name=`: balance_suite hosts several nodes, a name would rename them all
        node = Node(package=PACKAGE, executable=p['executable'],
                    parameters=p['parameters'], ros_arguments=p['ros_arguments'],
                    output='screen', emulate_tty=True)
        actions.append(node)
        actions.append(RegisterEventHandler(OnProcessExit(
            target_action=node, on_exit=exit_check(p['executable']))))
    names = ' | '.join(p['executable'] for p in procs)
    note = f"{title.format(**args)}: mode {args['mode']}, processes {names}"
    if args['mode'] == 'distributed' and args['record'] == 'true':
        note += (" (record:=true ignored: the in-process recorder is balance_suite's; "
                 'use ros2 bag record)')
    return [LogInfo(msg=note), GroupAction(actions)]


def launch_description(arguments: dict, make_graph, title: str):
    """DeclareLaunchArgument for each argument, then the graph (an OpaqueFunction)."""
    from launch.actions import DeclareLaunchArgument, OpaqueFunction

    from launch import LaunchDescription

    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, choices=choices,
                                description=text)
          for name, (default, choices, text) in arguments.items()),
        OpaqueFunction(function=lambda context: launch_actions(context, arguments,
                                                               make_graph, title)),
    ])


def generate_launch_description():
    """The mock graph in the chosen mode."""
    return launch_description(ARGUMENTS, graph, 'biped_balance mock graph')
