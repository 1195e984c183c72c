"""Reusable pieces of the `biped-balance` subcommands: parser, input types, path checks, JSON.

The parser and its errors are in `parsing`, the option value types in `values`, the path
checks in `paths`, strict JSON in `json_output`, numerical failures in `numeric`.
"""

from biped_balance.cli_support.json_output import NON_FINITE_KEY, json_dumps, json_safe
from biped_balance.cli_support.numeric import is_numeric_failure, numeric_guard
from biped_balance.cli_support.parsing import (
    GIVEN_ATTR,
    PROG,
    CliError,
    Command,
    Parser,
    blame,
    given,
)
from biped_balance.cli_support.paths import (
    check_distinct,
    check_output_dir,
    check_output_file,
    config_name,
    config_path,
)
from biped_balance.cli_support.values import Range, finite_float, float_list, ranged_float

__all__ = [
    'GIVEN_ATTR', 'NON_FINITE_KEY', 'PROG', 'CliError', 'Command', 'Parser', 'Range', 'blame',
    'check_distinct', 'check_output_dir', 'check_output_file', 'config_name', 'config_path',
    'finite_float', 'float_list', 'given', 'is_numeric_failure', 'json_dumps', 'json_safe',
    'numeric_guard', 'ranged_float',
]
