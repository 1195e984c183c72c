"""Command line entry point `biped-balance`: simulate, analyze, lqr, figures, report, runs."""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence

from biped_balance.cli_support import (
    PROG,
    CliError,
    Command,
    Parser,
)
from biped_balance.model_commands.commands import MODEL_COMMANDS

#: Internal parameter names -> the command-line flags that set them (error messages name
#: the flag the user typed, not the library's parameter).
FLAG_NAMES = {
    'dt_s': '--dt',
    'duration_s': '--duration',
    'ramp_s': '--ramp-time',
    'onset_s': '--onset',
    'body_mass_kg': '--body-mass',
    'com_distance_m': '--com-distance',
    'foot_half_length_m': '--half-foot-length',
    'body_inertia_kgm2': '--inertia',
    'foot_mass_kg': '--foot-mass',
    'kd': '--Kd',
    'kp': '--Kp',
    'kf': '--Kf',
    'theta_d_rad': '--theta-d',
    'dalpha_rad': '--dalpha',
    'ground_tilt_rad': '--alpha',
    'state_weights': '--state-weights',
    'input_weight': '--input-weight',
}
_FLAG_RE = re.compile(r'\b(' + '|'.join(sorted(FLAG_NAMES, key=len, reverse=True)) + r')\b')
_LEAD_RE = re.compile(r'^(--[A-Za-z-]+)(?: = | )')


def flag_message(reason: str) -> str:
    """Rewrite a library error so it names the command-line flags.

    ``'dt_s must be in (0, 0.1] s, got 0.0'`` -> ``'--dt: must be in (0, 0.1] s, got 0.0'``;
    other internal names in the text are replaced by their flags too.

    Args:
        reason: the one-line reason of a ValueError.

    Returns:
        The reason in the user's terms.
    """
    text = _FLAG_RE.sub(lambda m: FLAG_NAMES[m.group(1)], reason)
    if text != reason:
        lead = _LEAD_RE.match(text)
        if lead is not None and reason.split(' ', 1)[0] in FLAG_NAMES:
            text = f'{lead.group(1)}: {text[lead.end():]}'
    return text


def _build_parser(commands: Sequence[Command] | None = None) -> argparse.ArgumentParser:
    parser = Parser(prog=PROG, description='Balance control of Ito et al. 2017: the planar '
                    'model, its stability analysis and the paper\'s simulations.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', parser_class=Parser)
    sub.required = True
    for command in COMMANDS if commands is None else commands:
        # help is %-formatted by argparse (95 %% band), a description is printed as it is
        cmd = sub.add_parser(command.name, help=command.help,
                             description=command.description or command.help.replace('%%', '%'))
        command.add_arguments(cmd)
        cmd.set_defaults(run_command=command.run)
    return parser


#: The subcommands, in --help order. A new one is one entry: a `Command(name, help,
#: add_arguments, run)` built in its own module (e.g. `biped_balance.lockstep`), appended
#: here; it reuses `biped_balance.cli_support` for its options, paths and JSON.
COMMANDS: list[Command] = [*MODEL_COMMANDS]
from biped_balance.lockstep.cli import RUN_COMMAND  # noqa: E402  (the `run` subcommand)

COMMANDS.append(RUN_COMMAND)

from biped_balance.report.command import REPORT_COMMAND, RUNS_COMMAND  # noqa: E402

COMMANDS += [REPORT_COMMAND, RUNS_COMMAND]

from biped_balance.lab.replay_command import replay_command  # noqa: E402
from biped_balance.lab.tune_command import TUNE_COMMAND  # noqa: E402

COMMANDS += [TUNE_COMMAND, replay_command()]


def _one_line(exc: BaseException) -> str:
    text = str(exc)
    return text.splitlines()[0] if text else type(exc).__name__


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit status (2 on bad input, with a one-line reason).

    Args:
        argv: arguments without the program name (default sys.argv[1:]).

    Returns:
        0 on success, 2 on bad input (and on MemoryError), with a one-line reason.
    """
    try:
        args = _build_parser().parse_args(argv)
        return args.run_command(args)
    except CliError as exc:
        print(f'{PROG}: error: {_one_line(exc)}', file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f'{PROG}: error: {flag_message(_one_line(exc))}', file=sys.stderr)
        return 2
    except OSError as exc:
        name = f' {exc.filename}' if exc.filename else ''
        print(f'{PROG}: error: cannot write{name}: {exc.strerror or exc}', file=sys.stderr)
        return 2
    except MemoryError:
        print(f'{PROG}: error: out of memory (reduce --duration or use a larger --dt)',
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'{PROG}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
