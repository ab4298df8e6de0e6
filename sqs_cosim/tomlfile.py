"""Reading a TOML configuration file with one-line errors a user can act on.

Files come from other people (mappings, sweeps, vehicles): one that is not UTF-8, too large,
nested too deeply for the parser, or holds a date or time (no sqs-cosim key takes one) is
refused in one line, never a traceback."""

from __future__ import annotations

import datetime
import tomllib
from pathlib import Path
from typing import Any, Mapping, Sequence

from .errors import ConfigError

MAX_TOML_BYTES = 16 << 20  # a configuration file; the largest we ship is a few KB


def read_toml(path: str | Path, what: str) -> dict:
    """The parsed file; ConfigError naming `what` ("vehicle file", ...) if it cannot be read."""
    file = Path(path)
    try:
        with open(file, "rb") as handle:
            data = handle.read(MAX_TOML_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"cannot read {what} {file}: {exc.strerror}") from None
    if len(data) > MAX_TOML_BYTES:
        raise ConfigError(f"{what} {file} is larger than {MAX_TOML_BYTES >> 20} MB: not a configuration file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{what} {file} is not UTF-8 text (byte {exc.start} is 0x{data[exc.start]:02x}); "
                          "save it as UTF-8") from None
    try:
        parsed = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{what} {file} is not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{what} {file} nests arrays or tables too deeply to read") from None
    _refuse_dates(parsed, f"{what} {file}")
    return parsed


def _refuse_dates(parsed: dict, where: str) -> None:
    """No sqs-cosim key takes a date or a time: one is a typo that would fail later, far away."""
    pending = [("", parsed)]
    while pending:
        prefix, value = pending.pop()
        items = value.items() if isinstance(value, dict) else enumerate(value)
        for key, item in items:
            name = f"{prefix}.{key}" if isinstance(value, dict) and prefix else (
                str(key) if isinstance(value, dict) else f"{prefix}[{key}]")
            if isinstance(item, (datetime.date, datetime.time)):
                raise ConfigError(f"{where}: '{name}' is a date or time ({item}); sqs-cosim's keys take "
                                  "numbers, strings, booleans, arrays and tables")
            if isinstance(item, (dict, list)):
                pending.append((name, item))


def kind_of_table(table: Any, where: str, keys_of_kind: Mapping[str, Sequence[str]]) -> str:
    """The `kind` of one table of an array of tables whose kinds each take their own keys
    ([[manipulator]], [[sensor]]); a ConfigError naming `where` for a value that is no table, a
    kind not in `keys_of_kind`, or a key (besides `kind`) that its kind does not take."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where} must be a table")
    kind = table.get("kind")
    if kind not in keys_of_kind:
        raise ConfigError(f"{where}: 'kind' must be one of {', '.join(keys_of_kind)}, got {kind!r}")
    keys = keys_of_kind[kind]
    for key in table:
        if key != "kind" and key not in keys:
            raise ConfigError(f"{where}: unknown key '{key}' for kind '{kind}'; expected one of {', '.join(keys)}")
    return kind
