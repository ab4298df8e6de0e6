"""`sqs-cosim run` refuses an option that does not act in the chosen mode, in one line naming
the mode, from one table (`commands.run_modes.APPLIES`); the options that do act still work."""

from __future__ import annotations

import pytest

from sqs_cosim.cli import build_parser, main
from sqs_cosim.commands import run_modes
from sqs_cosim.commands.flags import given_options
from sqs_cosim.commands.run_modes import APPLIES, ARDUSUB, IN_PROCESS, IN_SYSTEM, LOCKSTEP, MODES, REALTIME

# The modes the flags choose; the plant chooses IN_SYSTEM (tests/test_system_run.py refuses its options).
FLAG_MODES = tuple(mode for mode in MODES if mode != IN_SYSTEM)

# The flags that choose each mode, and a valid value for every option of the table.
CHOOSE = {IN_PROCESS: ["--in-process"], LOCKSTEP: [], REALTIME: ["--realtime", "2"],
          ARDUSUB: ["--autopilot", "ardusub"]}
VALUE = {"--config": "c.toml", "--design": "d.npz", "--duration": "1", "--out": "o", "--no-plots": None,
         "--fmu": "p.fmu", "--ssp": "s.ssp", "--mapping": "m.toml", "--realtime": "2", "--timeout-ms": "30",
         "--loss-s": "3", "--retry-ms": "50", "--max-retries": "100", "--gcs": "udpout:127.0.0.1:14550",
         "--gcs-rate-hz": "10", "--origin": "1,2", "--tlog": "x.tlog", "--tlog-time": "sim", "--signing-key-file": "k.key",
         "--no-signing": None, "--cpu": "auto", "--autopilot": "generic", "--ardusub-params": "a.toml",
         "--ardusub-input": "manual_control", "--ardusub-gain": "0.5", "--ardusub-stale-ms": "300",
         "--ardusub-sitl": "build/sitl/bin/ardusub", "--in-process": None}


def _run_parser():
    parser = build_parser()
    subparsers = next(a for a in parser._actions if a.dest == "command")
    return subparsers.choices["run"]


def _flag(dest: str) -> str:
    return next(a.option_strings[0] for a in _run_parser()._actions if a.dest == dest)


def _argv(flag: str) -> list[str]:
    value = VALUE[flag]
    return [flag] if value is None else [flag, value]


def _refused(argv, message, tmp_path, capsys):
    assert main(["run", *argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err == f"sqs-cosim: error: {message}\n"
    assert not (tmp_path / "out").exists()


def test_every_option_of_run_is_in_the_table_and_those_of_some_modes_default_to_none():
    """So no option slips past the table, and one given with its default still counts."""
    options = [a for a in _run_parser()._actions if a.option_strings and a.dest != "help"]
    assert {a.dest for a in options} == set(APPLIES)
    for action in options:
        assert set(APPLIES[action.dest]) <= set(MODES), action.dest
        if set(APPLIES[action.dest]) != set(MODES):
            assert action.default is None, action.dest


# Every (option, mode) the table refuses, but an option with the mode it would choose instead.
INAPPLICABLE = [(dest, mode) for dest, modes in APPLIES.items() for mode in FLAG_MODES
                if mode not in modes and dest != "in_process" and not (dest == "realtime" and mode == LOCKSTEP)]


@pytest.mark.parametrize("dest, mode", INAPPLICABLE, ids=[f"{d}-{m}" for d, m in INAPPLICABLE])
def test_each_inapplicable_option_of_the_table_is_refused_naming_the_mode(dest, mode, tmp_path, capsys):
    flag = _flag(dest)
    _refused(CHOOSE[mode] + _argv(flag), run_modes.refusal(flag, mode), tmp_path, capsys)


@pytest.mark.parametrize("argv, message", [
    (["--in-process", "--no-signing"], "--no-signing has no effect with --in-process"),
    (["--in-process", "--origin", "10,20"], "--origin has no effect with --in-process"),
    (["--in-process", "--retry-ms", "50"], "--retry-ms has no effect with --in-process"),  # its default value
    (["--in-process", "--loss-s", "3"], "--loss-s has no effect with --in-process"),
    (["--in-process", "--max-retries", "100"], "--max-retries has no effect with --in-process"),
    (["--in-process", "--gcs-rate-hz", "10"], "--gcs-rate-hz has no effect with --in-process"),
    (["--in-process", "--autopilot", "generic"], "--autopilot has no effect with --in-process"),
    (["--in-process", "--autopilot", "ardusub"], "--autopilot has no effect with --in-process"),
    (["--loss-s", "2"], "--loss-s has no effect with MAVLink lockstep"),
    (["--timeout-ms", "30"], "--timeout-ms has no effect with MAVLink lockstep"),
    (["--realtime", "--retry-ms", "20"], "--retry-ms has no effect with --realtime"),
    (["--ardusub-gain", "0.5"], "--ardusub-gain has no effect with MAVLink lockstep"),
    (["--autopilot", "ardusub", "--gcs", "udpout:127.0.0.1:14550"], "--gcs has no effect with --autopilot ardusub"),
    (["--autopilot", "ardusub", "--max-retries", "3"], "--max-retries has no effect with --autopilot ardusub"),
])
def test_spelled_out_refusals(argv, message, tmp_path, capsys):
    _refused(argv, message, tmp_path, capsys)


def test_the_mode_is_chosen_by_its_flags():
    parser = build_parser()
    assert run_modes.mode_of(parser.parse_args(["run"])) == LOCKSTEP
    assert run_modes.mode_of(parser.parse_args(["run", "--realtime"])) == REALTIME
    assert run_modes.mode_of(parser.parse_args(["run", "--realtime", "--in-process"])) == IN_PROCESS
    assert run_modes.mode_of(parser.parse_args(["run", "--autopilot", "ardusub", "--realtime"])) == ARDUSUB
    assert run_modes.mode_of(parser.parse_args(["run", "--autopilot", "generic"])) == LOCKSTEP


@pytest.mark.parametrize("mode", FLAG_MODES)
def test_every_applicable_option_passes_the_table(mode):
    """Each option the table gives a mode gets past the check with that mode (the checks of
    its value come after, and are tested with each option)."""
    parser = build_parser()
    for dest, modes in APPLIES.items():
        if mode not in modes or dest == "in_process":
            continue
        flag = _flag(dest)
        args = parser.parse_args(["run", *CHOOSE[mode], *([] if flag in CHOOSE[mode] else _argv(flag))])
        assert run_modes.mode_of(args) == mode
        run_modes.check_options_apply(given_options(_run_parser(), args), mode)


def test_an_applicable_option_still_runs(tmp_path, capsys):
    """In process with --realtime and --no-plots; the lockstep run with its own --retry-ms and
    --no-signing runs elsewhere (test_mode_parity)."""
    out = tmp_path / "run"
    assert main(["run", "--in-process", "--realtime", "50", "--duration", "0.2", "--no-plots", "--out", str(out)]) == 0
    assert (out / "result.csv").exists()
