"""Configuration files from other people (issue #27): not UTF-8, too deep, too large, a date
where a number belongs, a folder: each one line naming the file, from every command that reads
one, and exit status 2."""

from __future__ import annotations

import pytest

from sqs_cosim.cli import main
from sqs_cosim.errors import ConfigError
from sqs_cosim.tomlfile import MAX_TOML_BYTES, read_toml

CASES = [
    ("deep.toml", ("a = " + "[" * 100_000 + "]" * 100_000).encode(), "nests arrays or tables too deeply to read"),
    ("latin1.toml", 'name = "caf\xe9"\n'.encode("latin-1"), "is not UTF-8 text (byte 11 is 0xe9); save it as UTF-8"),
    ("date.toml", b"[experiment]\nduration_s = 1979-05-27\n",
     ": 'experiment.duration_s' is a date or time (1979-05-27); sqs-cosim's keys take numbers, strings, booleans, "
     "arrays and tables"),
    ("nested_date.toml", b"x = [[1, 2], [3, 07:32:00]]\n", ": 'x[1][1]' is a date or time (07:32:00); sqs-cosim's keys take numbers, strings, booleans, arrays and tables"),
    ("big.toml", b"# " + b"x" * MAX_TOML_BYTES + b"\n", "is larger than 16 MB: not a configuration file"),
]


@pytest.mark.parametrize("name, data, message", CASES)
def test_a_hostile_file_is_one_line(tmp_path, name, data, message):
    file = tmp_path / name
    file.write_bytes(data)
    with pytest.raises(ConfigError) as refused:
        read_toml(file, "mapping file")
    text = str(refused.value)
    assert text.startswith(f"mapping file {file}") and text.endswith(message) and "\n" not in text


@pytest.mark.parametrize("name, data, message", CASES[:3])
def test_every_command_that_reads_one_says_so(tmp_path, capsys, name, data, message):
    file = tmp_path / name
    file.write_bytes(data)
    assert main(["design", str(file), "--out", str(tmp_path / "d.npz")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"sqs-cosim: error: experiment file {file}") and err.strip().endswith(message)
    assert err.count("\n") == 1 and not (tmp_path / "d.npz").exists()


def test_a_folder_is_not_a_file(tmp_path):
    with pytest.raises(ConfigError, match=f"^cannot read vehicle file {tmp_path}: Is a directory$"):
        read_toml(tmp_path, "vehicle file")


def test_a_good_file_reads_as_tomllib_reads_it(tmp_path):
    file = tmp_path / "ok.toml"
    file.write_text('a = 1\n[b]\nc = [1.5, "x", true]\n[[d]]\ne = {f = 2}\n')
    assert read_toml(file, "mapping file") == {"a": 1, "b": {"c": [1.5, "x", True]}, "d": [{"e": {"f": 2}}]}
