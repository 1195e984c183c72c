"""Tests of the CLI's shared pieces: parser, input types, path checks, JSON, numeric guard."""

import json
import math
import os
import warnings

import numpy as np
import pytest
import scipy.linalg

from biped_balance.cli_support import (
    CliError,
    Parser,
    Range,
    blame,
    check_distinct,
    check_output_dir,
    check_output_file,
    config_name,
    config_path,
    float_list,
    given,
    json_dumps,
    json_safe,
    numeric_guard,
    ranged_float,
)


def _parser():
    parser = Parser(prog='t')
    parser.add_argument('--weights', type=float_list(3), default=(1.0, 1.0, 1.0))
    parser.add_argument('--alpha', type=ranged_float(Range(-0.5, 0.5, 'rad')), default=0.1)
    parser.add_argument('--mass', type=float, default=4.0)
    return parser


@pytest.mark.parametrize('argv', [['--weights', '-1,1,1'], ['--weights=-1,1,1']])
def test_negative_number_lists_are_values_not_options(argv):
    args = _parser().parse_args(argv)
    assert args.weights == (-1.0, 1.0, 1.0)


@pytest.mark.parametrize('text', ['-1e-3', '-.25', '-0.1', '-5E-2'])
def test_negative_numbers_in_every_notation_are_values(text):
    assert _parser().parse_args(['--alpha', text]).alpha == float(text)


def test_a_missing_value_before_another_option_is_still_reported():
    with pytest.raises(CliError, match='expected one argument'):
        _parser().parse_args(['--alpha', '--mass', '3'])


def test_parser_errors_are_one_line_cli_errors():
    with pytest.raises(CliError) as info:
        _parser().parse_args(['--bogus'])
    assert '\n' not in str(info.value)
    assert 'unrecognized arguments: --bogus' in str(info.value)


@pytest.mark.parametrize(('text', 'reason'), [
    ('1,2', 'needs 3 comma-separated values, got 2'),
    ('1,x,2', "'x' is not a number"),
    ('1,nan,2', "'nan' is not finite"),
    (',,', "'' is not a number"),
])
def test_float_list_refuses_bad_lists(text, reason):
    with pytest.raises(CliError, match='^--weights: ' + reason):
        _parser().parse_args(['--weights', text])


def test_float_list_range_names_the_value():
    convert = float_list(rng=Range(0.0, 10.0))
    assert convert('0, 10') == (0.0, 10.0)
    with pytest.raises(Exception, match=r'value 2 \(11\) is outside the stated range \[0, 10\]'):
        convert('1,11')


@pytest.mark.parametrize('text', ['1e6', '-0.6', 'inf', '-inf', 'nan', '', 'abc'])
def test_ranged_float_refuses_out_of_range_and_non_numbers(text):
    with pytest.raises(CliError, match=r'^--alpha: '):
        _parser().parse_args(['--alpha', text])


def test_range_text_and_check():
    assert Range(0, 1000, 'kg', lo_open=True).text() == '(0, 1000] kg'
    assert Range(None, 3).text() == '(-inf, 3]'
    assert Range(0).text() == '[0, inf)'
    assert not Range(0, 1, lo_open=True).contains(0.0)
    assert Range(0, 1).check('--x', 1.0) == 1.0
    with pytest.raises(CliError, match=r'^--x: 2 is outside the stated range \[0, 1\]$'):
        Range(0, 1).check('--x', 2.0)
    with pytest.raises(CliError, match='--x: nan is outside'):
        Range(0, 1).check('--x', math.nan)


def test_given_records_the_typed_options_even_abbreviated_or_equal_to_default():
    args = _parser().parse_args(['--mas', '4', '--alpha=0.2'])
    assert given(args) == {'--mass', '--alpha'}
    assert given(_parser().parse_args([])) == frozenset()
    assert blame(args, ['--weights', '--mass']) == ['--mass']
    assert blame(args, ['--weights']) == ['--weights']  # none typed: name them all


def test_given_works_through_subparsers():
    parser = Parser(prog='t')
    sub = parser.add_subparsers(dest='command', parser_class=Parser)
    cmd = sub.add_parser('go')
    cmd.add_argument('--body-mass', type=float, default=4.0)
    cmd.add_argument('--inertia', type=float, default=0.15)
    args = parser.parse_args(['go', '--body-mass', '100'])
    assert given(args) == {'--body-mass'}


# --- config files ----------------------------------------------------------------------

def test_config_name_keeps_the_dot_slash_and_refuses_empty():
    assert config_name('./x.yaml') == './x.yaml'
    with pytest.raises(Exception, match='empty file name'):
        config_name('  ')


def test_config_file_with_dot_slash_is_taken_from_the_current_directory(tmp_path, monkeypatch):
    # Fails before the fix: Path('./x.yaml').parent == Path('.'), so './x.yaml' was looked
    # up in the config directories and not found in the current one.
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv('BIPED_BALANCE_CONFIG_DIR', raising=False)
    (tmp_path / 'x.yaml').write_text('a: 1\n')
    assert config_path('--scenario-file', './x.yaml') == tmp_path / 'x.yaml'
    (tmp_path / 'sub').mkdir()
    (tmp_path / 'sub' / 'y.yaml').write_text('a: 1\n')
    assert config_path('--scenario-file', 'sub/y.yaml').is_file()
    assert config_path('--scenario-file', str(tmp_path / 'x.yaml')).is_file()


def test_dot_slash_name_is_not_taken_from_the_config_dirs(tmp_path, monkeypatch):
    cfg = tmp_path / 'cfg'
    cfg.mkdir()
    (cfg / 'only_here.yaml').write_text('a: 1\n')
    monkeypatch.setenv('BIPED_BALANCE_CONFIG_DIR', str(cfg))
    monkeypatch.chdir(tmp_path)
    assert config_path('--f', 'only_here.yaml') == cfg / 'only_here.yaml'  # bare: searched
    with pytest.raises(CliError, match=r'^--f: config file not found: only_here.yaml'):
        config_path('--f', './only_here.yaml')  # a directory part: used as given


def test_config_path_names_the_option_when_missing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(CliError, match=r"^--scenario-file: config file 'nope.yaml' not found"):
        config_path('--scenario-file', 'nope.yaml')
    with pytest.raises(CliError, match='--scenario-file: empty file name'):
        config_path('--scenario-file', '')


# --- output paths ------------------------------------------------------------------------

def test_check_output_dir(tmp_path):
    assert check_output_dir('--out', str(tmp_path)) == tmp_path
    assert check_output_dir('--out', str(tmp_path / 'a' / 'b')) == tmp_path / 'a' / 'b'
    assert not (tmp_path / 'a').exists()  # nothing is created by the check
    blocker = tmp_path / 'file'
    blocker.write_text('x')
    with pytest.raises(CliError, match=r'^--out: .*file exists and is not a directory'):
        check_output_dir('--out', str(blocker))
    with pytest.raises(CliError, match=r'^--out: cannot create .*: .*file is a file'):
        check_output_dir('--out', str(blocker / 'sub'))
    with pytest.raises(CliError, match=r'^--bag: .* exists already'):
        check_output_dir('--bag', str(tmp_path), new=True)
    assert check_output_dir('--bag', str(tmp_path / 'bag'), new=True) == tmp_path / 'bag'


@pytest.mark.parametrize('value', ['', '   '])
def test_empty_output_paths_are_refused(value):
    with pytest.raises(CliError, match=r'^--out: empty path'):
        check_output_dir('--out', value)
    with pytest.raises(CliError, match=r'^--csv: empty path'):
        check_output_file('--csv', value)


@pytest.mark.skipif(os.name != 'posix' or os.geteuid() == 0, reason='root writes anywhere')
def test_unwritable_directories_are_refused(tmp_path):
    locked = tmp_path / 'locked'
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(CliError, match='not writable'):
            check_output_dir('--out', str(locked / 'new'))
        with pytest.raises(CliError, match='not writable'):
            check_output_file('--csv', str(locked / 'x.csv'))
    finally:
        locked.chmod(0o700)


def test_check_output_file(tmp_path):
    assert check_output_file('--csv', str(tmp_path / 'run.csv')) == tmp_path / 'run.csv'
    with pytest.raises(CliError, match=r'^--csv: .* is a directory, not a file'):
        check_output_file('--csv', str(tmp_path))
    with pytest.raises(CliError, match=r'^--csv: cannot write .*run.csv: .*no does not exist'):
        check_output_file('--csv', str(tmp_path / 'no' / 'run.csv'))
    blocker = tmp_path / 'file'
    blocker.write_text('x')
    with pytest.raises(CliError, match=r'^--csv: cannot write .*: .*file is a file'):
        check_output_file('--csv', str(blocker / 'run.csv'))
    with pytest.raises(CliError, match=r'^--plot: .*run.txt: the file name must end in .png'):
        check_output_file('--plot', str(tmp_path / 'run.txt'), suffixes=('.png',))
    assert check_output_file('--plot', str(tmp_path / 'R.PNG'), suffixes=('.png',))
    with pytest.raises(CliError, match=r"^--csv: '-' \(standard output\) is not supported"):
        check_output_file('--csv', '-')


def test_too_long_names_are_refused_before_the_work(tmp_path):
    name = 'a' * 300
    with pytest.raises(CliError, match=r"^--csv: the name 'a{40}'\.\.\. is longer than a file"):
        check_output_file('--csv', str(tmp_path / f'{name}.csv'))
    with pytest.raises(CliError, match=r'^--out: the name .* is longer than'):
        check_output_dir('--out', str(tmp_path / name / 'x'))


def test_long_values_are_cut_in_messages():
    with pytest.raises(CliError) as info:
        _parser().parse_args(['--alpha', '1' * 400])
    assert len(str(info.value)) < 100 and "'... is not finite" in str(info.value)


def test_check_distinct(tmp_path):
    check_distinct({'--csv': tmp_path / 'a', '--plot': tmp_path / 'b', '--x': None})
    with pytest.raises(CliError, match=r'^--plot: .* is also the --csv output'):
        check_distinct({'--csv': tmp_path / 'a', '--plot': tmp_path / '.' / 'a'})


# --- JSON --------------------------------------------------------------------------------

def test_json_safe_nulls_non_finite_numbers_and_says_where():
    data = {'a': math.nan, 'b': [1.0, math.inf, np.float64(-np.inf)], 'c': {'d': np.int64(3)},
            'e': np.array([1.5, np.nan]), 'f': (True, None, 'nan')}
    safe, found = json_safe(data)
    assert safe == {'a': None, 'b': [1.0, None, None], 'c': {'d': 3}, 'e': [1.5, None],
                    'f': [True, None, 'nan']}
    assert found == {'a': 'nan', 'b.1': 'inf', 'b.2': '-inf', 'e.1': 'nan'}
    assert isinstance(safe['c']['d'], int)


def test_json_dumps_is_strict_json_with_a_non_finite_field():
    text = json_dumps({'gain_margin': math.inf, 'x': 1.0})
    assert 'Infinity' not in text and 'NaN' not in text
    data = json.loads(text)
    assert data == {'gain_margin': None, 'x': 1.0, 'non_finite': {'gain_margin': 'inf'}}
    assert json.loads(json_dumps({'x': 1.0}))['non_finite'] == {}
    with pytest.raises(ValueError, match='non_finite'):
        json_dumps({'non_finite': 1})


# --- numeric guard -----------------------------------------------------------------------

def test_numeric_guard_turns_runtime_warnings_into_one_line_errors():
    with pytest.raises(CliError) as info, numeric_guard(['--body-mass'], 'the simulation'):
        np.float64(1e300) * np.float64(1e300)
    text = str(info.value)
    assert text.startswith('--body-mass: the simulation failed numerically (a number overflowed)')
    assert '\n' not in text and 'RuntimeWarning' not in text


def test_numeric_guard_hides_scipy_texts():
    with pytest.raises(CliError) as info, numeric_guard(['--inertia', '--body-mass'], 'the LQR'):
        scipy.linalg.solve_continuous_are(np.array([[np.inf]]), np.ones((1, 1)),
                                          np.ones((1, 1)), np.ones((1, 1)))
    text = str(info.value)
    assert text.startswith('--inertia, --body-mass: the LQR failed numerically')
    assert 'must not contain' not in text


def test_numeric_guard_catches_linalg_errors():
    with pytest.raises(CliError, match='a matrix is singular'), numeric_guard(['--a'], 'x'):
        np.linalg.inv(np.zeros((2, 2)))


def test_numeric_guard_passes_our_own_validation_errors_and_other_warnings():
    with pytest.raises(ValueError, match=r'^dt_s must be'), numeric_guard(['--dt'], 'x'):
        msg = 'dt_s must be in (0, 0.1] s'
        raise ValueError(msg)
    with warnings.catch_warnings(record=True) as seen, numeric_guard(['--a'], 'x'):
        warnings.simplefilter('always')
        warnings.warn('just a note', UserWarning, stacklevel=1)
    assert [str(w.message) for w in seen] == ['just a note']
