"""FMU archives from other people, built hostile at test time (issue #27): a member that would
leave its folder, a link, a bomb, an oversized description. Each is refused in one line before
anything of it is written or held, and nothing stays behind."""

from __future__ import annotations

import stat
import tempfile
import zipfile
from pathlib import Path

import pytest

from sqs_cosim.cli import main
from sqs_cosim.errors import ArchiveError
from sqs_cosim.fmu.slave import FmuSlave
from sqs_cosim.fmu.unpack import ArchiveLimits, extract_archive


def with_member(fmu: Path, out: Path, info: zipfile.ZipInfo | str, data: bytes = b"planted\n",
                compress: int = zipfile.ZIP_STORED) -> Path:
    """A copy of the FMU `fmu` with one more member."""
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as copy:
        for item in source.infolist():
            copy.writestr(item, source.read(item))
        copy.writestr(info, data, compress_type=compress)
    return out


def link_member(name: str) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name)
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    return info


@pytest.fixture
def temp_dir(tmp_path, monkeypatch):
    """TMPDIR for the FMU's extraction: checked empty after each refusal."""
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


@pytest.mark.parametrize("name, problem", [
    ("../escaped.txt", "a '..' in its path"),
    ("resources/../../escaped.txt", "a '..' in its path"),
    ("/tmp/sqs-cosim-escaped.txt", "an absolute path"),
    ("C:/escaped.txt", "an absolute path"),
    ("resources\\..\\escaped.txt", "a backslash in its name (not a portable zip path)"),
    ("resources/" + "x" * 300, "a name too long for a file system"),
])
def test_a_member_that_would_leave_its_folder_is_refused(plant_fmus, tmp_path, temp_dir, name, problem):
    fmu = with_member(plant_fmus[2], tmp_path / "hostile.fmu", name)
    with pytest.raises(ArchiveError) as refused:
        FmuSlave(fmu)
    assert str(refused.value) == f"hostile.fmu: member {name!r} has {problem}: refused"
    assert list(temp_dir.iterdir()) == []
    assert not (tmp_path / "escaped.txt").exists() and not Path("/tmp/sqs-cosim-escaped.txt").exists()


def test_a_link_member_is_refused(plant_fmus, tmp_path, temp_dir):
    fmu = with_member(plant_fmus[2], tmp_path / "hostile.fmu", link_member("resources/passwd"), b"/etc/passwd")
    with pytest.raises(ArchiveError, match=r"member 'resources/passwd' has a symbolic link: refused"):
        FmuSlave(fmu)
    assert list(temp_dir.iterdir()) == []


def test_a_member_twice_is_refused(plant_fmus, tmp_path, temp_dir):
    fmu = with_member(plant_fmus[2], tmp_path / "hostile.fmu", "resources/a.txt")
    with zipfile.ZipFile(fmu, "a") as archive:
        archive.writestr("resources/./a.txt", b"the other one")
    with pytest.raises(ArchiveError, match=r"member 'resources/./a.txt' is in the archive twice"):
        FmuSlave(fmu)


def test_a_bomb_is_refused_from_the_directory_before_anything_is_written(plant_fmus, tmp_path, temp_dir,
                                                                       monkeypatch):
    """8 MiB of zeros deflate to 8 KB: under a 4 MB limit the archive is refused by what its
    directory says, and TMPDIR stays empty (the same check bounds a 2 GiB member)."""
    monkeypatch.setenv("SQS_COSIM_MAX_UNPACKED_MB", "4")
    fmu = with_member(plant_fmus[2], tmp_path / "bomb.fmu", "resources/zeros.bin", bytes(8 << 20),
                      zipfile.ZIP_DEFLATED)
    assert fmu.stat().st_size < 200_000
    with pytest.raises(ArchiveError) as refused:
        FmuSlave(fmu)
    assert str(refused.value) == ("bomb.fmu unpacks to more than 4 MB "
                                  "(set SQS_COSIM_MAX_UNPACKED_MB above 4 to allow more)")
    assert list(temp_dir.iterdir()) == []
    monkeypatch.setenv("SQS_COSIM_MAX_UNPACKED_MB", "16")  # raised, the same FMU runs
    with FmuSlave(fmu) as slave:
        assert (Path(slave._unzip_dir) / "resources" / "zeros.bin").stat().st_size == 8 << 20


def test_an_oversized_description_is_refused_before_it_is_read(plant_fmus, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("SQS_COSIM_MAX_DESCRIPTION_MB", "1")
    fmu = tmp_path / "inflated.fmu"
    with zipfile.ZipFile(plant_fmus[2]) as source, zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as copy:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b"<fmiModelDescription", b"<!--" + b" " * (3 << 20) + b"-->\n<fmiModelDescription", 1)
            copy.writestr(item.filename, data)
    assert main(["fmu", "info", str(fmu)]) == 2
    assert capsys.readouterr().err.strip() == (
        "sqs-cosim: error: inflated.fmu: modelDescription.xml is 3 MB unpacked, more than 1 MB "
        "(set SQS_COSIM_MAX_DESCRIPTION_MB above 1 to allow more)")


def test_too_many_members_are_refused(plant_fmus, tmp_path, monkeypatch):
    import zipfile

    with zipfile.ZipFile(plant_fmus[2]) as archive:
        members = len(archive.infolist())  # the FMU's own count, whatever files it carries
    monkeypatch.setenv("SQS_COSIM_MAX_MEMBERS", "3")
    with pytest.raises(ArchiveError, match=rf"^sqs_plant_fmi2.fmu has {members} members, more than 3 "
                                           r"\(set SQS_COSIM_MAX_MEMBERS above 3 to allow more\)$"):
        FmuSlave(plant_fmus[2])


@pytest.mark.parametrize("text", ["0", "-5", "lots", "1.5"])
def test_a_limit_must_be_a_positive_whole_number(monkeypatch, text):
    monkeypatch.setenv("SQS_COSIM_MAX_MEMBERS", text)
    with pytest.raises(ArchiveError, match=f"SQS_COSIM_MAX_MEMBERS must be a positive whole number, got '{text}'"):
        ArchiveLimits.from_environment()


def test_a_failed_extraction_leaves_nothing(plant_fmus, tmp_path):
    """A member whose bytes do not match its CRC, after good ones: the extraction stops there
    and removes every file it had written."""
    fmu = with_member(plant_fmus[2], tmp_path / "damaged.fmu", "zz_last.bin", b"A" * 1000)
    data = bytearray(fmu.read_bytes())
    at = data.rindex(b"A" * 1000)
    data[at:at + 10] = b"B" * 10  # stored, so the CRC no longer matches
    fmu.write_bytes(bytes(data))
    folder = tmp_path / "out"
    folder.mkdir()
    with pytest.raises(ArchiveError, match=r"cannot extract damaged.fmu into .*: Bad CRC-32 for file 'zz_last.bin'"):
        extract_archive(fmu, folder, "damaged.fmu")
    assert list(folder.iterdir()) == []


def test_a_good_fmu_still_extracts_every_member(plant_fmus, tmp_path):
    folder = tmp_path / "out"
    folder.mkdir()
    extract_archive(plant_fmus[3], folder, "plant.fmu")
    with zipfile.ZipFile(plant_fmus[3]) as archive:
        files = sorted(i.filename for i in archive.infolist() if not i.is_dir())
    assert sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()) == files
