"""Typed exceptions of sqs-cosim, every one of them here (docs/design.md lists them).

Each subclasses the built-in that fits, so callers may catch either. The CLI turns every
`SqsCosimError` into one line on stderr and a non-zero exit; anything else is a bug.
`RunStopped` is no error: it carries a request to stop (a signal, a sweep's timeout) to the
loop, which ends the run incomplete with its reason.
"""


class SqsCosimError(Exception):
    """Base of every error that is the user's to fix (bad file, bad input, bad FMU)."""

    exit_status = 2  # the command's, for a mistake in what it was given


class ConfigError(SqsCosimError, ValueError):
    """A configuration or parameter file is invalid; the message names the key."""


class UnitError(ConfigError):
    """Two units that do not convert: one unknown, or of another dimension. The mapping check
    words it for the variable, with who stated each unit and the fix."""


class FmuError(SqsCosimError, RuntimeError):
    """An FMU call failed; the message carries the FMU's own log line where there is one."""


class ArchiveError(SqsCosimError, ValueError):
    """An FMU or SSP archive is refused before anything of it is written or held: a member
    whose path would leave its folder, a link or special file, or more than a stated limit."""


class NativeBuildError(SqsCosimError, RuntimeError):
    """Compiling one of sqs-cosim's C parts (the plant FMU, the controller's step) failed."""


class FmuBuildError(NativeBuildError):
    """Building the plant FMU from its C sources failed."""


class SingularityError(SqsCosimError, ArithmeticError):
    """Euler-angle kinematics at (or too near) pitch = +-90 degrees."""


class NonFiniteError(SqsCosimError, ArithmeticError):
    """A state the controller was given, or an estimate its update would make, is NaN or
    infinite: refused, the message names which; the controller's estimates stay as they were."""


class AutopilotError(SqsCosimError, RuntimeError):
    """A real (or emulated) autopilot refused what the controller needs, or is not set up
    for it: the message names what and, where there is one, the fix (a parameter to set)."""


class RecorderError(SqsCosimError, OSError):
    """The result writer process failed; the message says how. A run that meets it ends
    incomplete with this reason, keeping every row the writer had written."""

    exit_status = 1  # the machine's (a full disk), not the input's


class ClusterError(SqsCosimError, RuntimeError):
    """The Dask cluster cannot be reached or cannot run the cases (no worker, other versions)."""


class RunStopped(BaseException):
    """The run was asked to stop (SIGTERM, or a sweep case's timeout): not an error of the
    user's, so not an SqsCosimError; the master ends the run incomplete with its reason. A
    BaseException, as KeyboardInterrupt is: raised by a signal handler wherever the main thread
    is, it must pass every `except Exception` (a sweep's client took a SIGTERM that landed in
    its wait for a case's result as that case's failure, and ran on to the end)."""


class LinkError(SqsCosimError, ConnectionError):
    """The MAVLink peer did not answer as the protocol requires; the message says how."""


class MismatchError(SqsCosimError, ValueError):
    """The two sides of a MAVLink run do not agree on what they must share (the profile, the
    experiment, its layout and vehicle, the design): the message names the first difference
    and the fix. Found at connect, before the first step."""


class StationStopped(Exception):
    """A signal asked the ArduSub station to stop (its watchdog still runs): not an error."""


def describe_error(exc: BaseException) -> str:
    """One line for an exception that is not a user's mistake: an OSError by its strerror and
    file ("No space left on device: results/run/result.csv"), anything else by type and text."""
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror + (f": {exc.filename}" if exc.filename else "")
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted (SIGINT)"
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
