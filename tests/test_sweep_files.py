"""The sweep worker's file cache serves a file only after its whole content hashes to the
case's digest, and only from a folder that is this user's and private (issue #27)."""

from __future__ import annotations

import hashlib
import os
import tempfile

import pytest

from sqs_cosim.errors import ConfigError
from sqs_cosim.sweep.files import FilePayload, materialize, worker_files_dir


@pytest.fixture
def temp_dir(tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    return tmp_path


def payload(data: bytes, name: str = "plant.fmu") -> FilePayload:
    return FilePayload(name, hashlib.sha256(data).hexdigest(), data)


def test_a_file_is_written_once_and_reused(temp_dir):
    first = materialize(payload(b"model bytes"))
    assert first.read_bytes() == b"model bytes"
    written = first.stat().st_mtime_ns
    os.utime(first, ns=(written - 10**9, written - 10**9))  # any rewrite would move the time again
    assert materialize(payload(b"model bytes")) == first
    assert first.stat().st_mtime_ns == written - 10**9
    cache = temp_dir / f"sqs-cosim-sweep-{os.getuid()}"
    assert oct(cache.stat().st_mode & 0o777) == "0o700"


def test_a_planted_file_of_the_same_size_is_never_served(temp_dir):
    genuine = payload(b"genuine plant FMU")
    path = materialize(genuine)
    path.write_bytes(b"planted plant FMU")  # same size, other bytes
    assert len(path.read_bytes()) == len(genuine.data)
    served = materialize(genuine)
    assert served.read_bytes() == b"genuine plant FMU"


def test_a_link_in_place_of_the_file_is_replaced_not_followed(temp_dir):
    genuine = payload(b"genuine")
    path = materialize(genuine)
    elsewhere = temp_dir / "elsewhere"
    elsewhere.write_bytes(b"genuine")  # even with the right bytes behind it
    path.unlink()
    path.symlink_to(elsewhere)
    served = materialize(genuine)
    assert not served.is_symlink() and served.read_bytes() == b"genuine"


def test_a_cache_folder_others_may_write_is_refused(temp_dir):
    cache = temp_dir / f"sqs-cosim-sweep-{os.getuid()}"
    cache.mkdir(mode=0o777)
    cache.chmod(0o777)
    with pytest.raises(ConfigError, match=r"is not this user's private folder \(mode 0777\): remove it"):
        worker_files_dir()


def test_a_cache_folder_of_ours_that_others_could_only_read_is_closed(temp_dir):
    cache = temp_dir / f"sqs-cosim-sweep-{os.getuid()}"
    cache.mkdir()
    cache.chmod(0o755)  # as an older sqs-cosim made it
    assert worker_files_dir() == cache / "files"
    assert oct(cache.stat().st_mode & 0o777) == "0o700"


def test_a_cache_folder_that_is_a_link_is_refused(temp_dir):
    target = temp_dir / "theirs"
    target.mkdir(mode=0o700)
    (temp_dir / f"sqs-cosim-sweep-{os.getuid()}").symlink_to(target)
    with pytest.raises(ConfigError, match=r"\(not a folder\)"):
        materialize(payload(b"x"))


@pytest.mark.skipif(os.getuid() != 0, reason="only root can give a folder to another user")
def test_a_cache_folder_of_another_user_is_refused(temp_dir):
    cache = temp_dir / f"sqs-cosim-sweep-{os.getuid()}"
    cache.mkdir(mode=0o700)
    os.chown(cache, 4242, 4242)
    with pytest.raises(ConfigError, match=r"\(owned by uid 4242\)"):
        worker_files_dir()


def test_a_payload_whose_bytes_do_not_match_its_digest_is_refused(temp_dir):
    damaged = FilePayload("plant.fmu", hashlib.sha256(b"one").hexdigest(), b"two")
    with pytest.raises(ConfigError, match="does not match its digest"):
        materialize(damaged)


@pytest.mark.parametrize("name", ["../plant.fmu", "/etc/plant.fmu", "..", "sub/plant.fmu"])
def test_a_payload_name_is_a_plain_file_name(temp_dir, name):
    with pytest.raises(ConfigError, match="must be a plain file name"):
        materialize(payload(b"x", name))
    assert sorted(p.name for p in temp_dir.iterdir()) in ([], [f"sqs-cosim-sweep-{os.getuid()}"])
