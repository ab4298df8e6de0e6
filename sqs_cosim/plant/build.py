"""Build the plant FMUs (FMI 2.0 and 3.0 Co-Simulation) from their C sources with gcc.

`ensure_plant_fmu(2)` is what callers use: it rebuilds only when an FMU is missing or the
stamp (sha256 of the C sources, the generator output and the vehicle TOML) changed. Both
FMUs are built in a temporary directory inside the build directory and then moved into
place with os.replace, under a lock file, so a concurrent or interrupted build never leaves
a half-written FMU; the stamp is written last.

Building needs Linux (gcc, a shared library for binaries/<linux platform>). Each FMU holds
its modelDescription.xml (dated: SOURCE_DATE_EPOCH if set, else the build's time), the
binary, the C sources, the license (documentation/licenses/license.txt) and, under
extra/org.fmi-standard.fmi-ls-ref/, the reference result of its default experiment computed
by that binary (`reference.default_experiment_result`). Members are written 0644 (the binary
0755) whatever the umask.
"""

from __future__ import annotations

import hashlib
import os
import platform
import shutil
import tempfile
import time
import zipfile
from importlib import resources
from pathlib import Path

from ..cbuild import COMMON_CFLAGS, build_lock, run_gcc
from ..errors import FmuBuildError
from ..vehicle.vehicle_file import default_vehicle_path, load_vehicle
from .generate import (
    C_SOURCES,
    COMPILE_UNITS,
    COPYRIGHT,
    GENERATED_C,
    LICENSE_MEMBER,
    LS_REF_DIR,
    MODEL_IDENTIFIER,
    REFERENCE_RESULT,
    generate_files,
)

FMU_NAMES = {2: "sqs_plant_fmi2.fmu", 3: "sqs_plant_fmi3.fmu"}
STAMP_NAME = "sqs_plant.stamp"
GENERATED_DIR_NAME = "generated"
CFLAGS = (
    *COMMON_CFLAGS, "-shared",
    # Only the FMI functions (FMI2_Export / FMI3_Export = visibility default) are exported.
    "-fvisibility=hidden",
)


def _package_root() -> Path:
    return Path(__file__).resolve().parents[2]


def _checkout_source_dir() -> Path | None:
    candidate = _package_root() / "fmus" / "plant"
    return candidate if (candidate / "plant_model.c").is_file() else None


def plant_source_dir() -> Path:
    """The C sources: the checkout's fmus/plant, else the installed sqs_cosim.plant.c_sources."""
    checkout = _checkout_source_dir()
    if checkout is not None:
        return checkout
    installed = Path(str(resources.files("sqs_cosim.plant") / "c_sources"))
    if (installed / "plant_model.c").is_file():
        return installed
    raise FmuBuildError(
        "plant C sources not found: neither <checkout>/fmus/plant nor the installed package data "
        "sqs_cosim/plant/c_sources holds plant_model.c; reinstall sqs-cosim"
    )


def default_build_dir() -> Path:
    """The checkout's fmus/build/ when running from a source checkout, else a user cache dir."""
    if _checkout_source_dir() is not None:
        return _package_root() / "fmus" / "build"
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(cache) / "sqs-cosim" / "fmus"


def fmi_headers_dir() -> Path:
    """The FMI 2 and 3 headers shipped with fmpy."""
    import fmpy

    path = Path(fmpy.__file__).parent / "c-code"
    if not (path / "fmi2Functions.h").is_file() or not (path / "fmi3Functions.h").is_file():
        raise FmuBuildError(f"FMI headers not found in {path}; reinstall fmpy (pip install 'fmpy>=0.3.32')")
    return path


def binary_dirs() -> dict[int, str]:
    """binaries/<platform> per FMI version for this machine (FMI 2 names, FMI 3 tuples)."""
    machine = platform.machine().lower()
    arch = {"amd64": "x86_64", "arm64": "aarch64"}.get(machine, machine)
    if platform.system() != "Linux":
        raise FmuBuildError(f"building the plant FMU is supported on Linux only, not {platform.system()}")
    fmi2 = {"x86_64": "linux64", "i686": "linux32", "i386": "linux32"}.get(arch, f"{arch}-linux")
    return {2: fmi2, 3: f"{arch}-linux"}


def _resolve(source_dir, vehicle) -> tuple[Path, Path]:
    src = Path(source_dir) if source_dir is not None else plant_source_dir()
    for name in C_SOURCES:
        if not (src / name).is_file():
            raise FmuBuildError(f"plant C source {src / name} is missing")
    toml = Path(vehicle) if vehicle is not None else default_vehicle_path()
    return src, toml


def _stamp(src: Path, toml: Path, generated: dict[str, str]) -> str:
    digest = hashlib.sha256()
    for name in C_SOURCES:
        digest.update(name.encode() + b"\0" + (src / name).read_bytes() + b"\0")
    for name in sorted(generated):
        digest.update(name.encode() + b"\0" + generated[name].encode() + b"\0")
    digest.update(toml.read_bytes())
    digest.update(license_text().encode())
    digest.update(" ".join(CFLAGS).encode())
    return digest.hexdigest()


def _up_to_date(build_dir: Path, stamp: str) -> bool:
    stamp_file = build_dir / STAMP_NAME
    return (
        stamp_file.is_file()
        and stamp_file.read_text(encoding="utf-8").strip() == stamp
        and all((build_dir / name).is_file() for name in FMU_NAMES.values())
    )


def _compile(fmi_version: int, src: Path, gen: Path, output: Path) -> None:
    units = [str((gen if name in GENERATED_C else src) / name) for name in COMPILE_UNITS[fmi_version]]
    run_gcc([*CFLAGS, f"-I{fmi_headers_dir()}", f"-I{gen}", f"-I{src}", *units, "-o", str(output), "-lm"],
            f"the FMI {fmi_version} plant FMU", FmuBuildError)


def license_text() -> str:
    """The repository's LICENSE (a checkout), else the installed distribution's, else the
    license's one-line notice."""
    checkout = _package_root() / "LICENSE"
    if checkout.is_file():
        return checkout.read_text(encoding="utf-8")
    try:
        from importlib.metadata import distribution

        for file in distribution("sqs-cosim").files or ():
            if file.name in ("LICENSE", "LICENSE.txt"):
                return file.read_text(encoding="utf-8")
    except Exception:  # no metadata (a source tree without an install): the notice below
        pass
    return f"MIT License\n\n{COPYRIGHT}\n"


def generation_time() -> tuple[str, tuple[int, int, int, int, int, int]]:
    """(xs:dateTime, zip date_time) of this build: SOURCE_DATE_EPOCH if set (reproducible
    builds), else now; UTC."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    moment = time.gmtime(int(epoch) if epoch and epoch.isdigit() else None)
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", moment), tuple(max(v, 0) for v in moment[:6])


def _member(fmu: zipfile.ZipFile, name: str, data: bytes, date_time, executable: bool = False) -> None:
    """One archive member with normal permissions (0644, the binary 0755), whatever the umask."""
    info = zipfile.ZipInfo(name, date_time=(max(date_time[0], 1980),) + tuple(date_time[1:]))
    info.create_system = 3  # Unix: the mode below is what unzip applies
    info.external_attr = ((0o100755 if executable else 0o100644) & 0xFFFF) << 16
    info.compress_type = zipfile.ZIP_DEFLATED
    fmu.writestr(info, data)


def _write_fmu(fmi_version: int, src: Path, gen: Path, generated: dict[str, str], binary: Path,
               fmu_path: Path, date_time, extra: dict[str, str] | None = None) -> None:
    platform_dir = binary_dirs()[fmi_version]
    with zipfile.ZipFile(fmu_path, "w", zipfile.ZIP_DEFLATED) as fmu:
        _member(fmu, "modelDescription.xml", generated[f"modelDescription_fmi{fmi_version}.xml"].encode(), date_time)
        _member(fmu, f"binaries/{platform_dir}/{MODEL_IDENTIFIER}.so", binary.read_bytes(), date_time,
                executable=True)
        for name in C_SOURCES:
            if name.endswith(".c") and name not in COMPILE_UNITS[fmi_version]:
                continue  # each FMU ships the C files it is built from (its own wrapper only)
            _member(fmu, f"sources/{name}", (src / name).read_bytes(), date_time)
        for name in GENERATED_C:
            _member(fmu, f"sources/{name}", (gen / name).read_bytes(), date_time)
        if fmi_version == 3:
            _member(fmu, "sources/buildDescription.xml", generated["buildDescription_fmi3.xml"].encode(), date_time)
        _member(fmu, LICENSE_MEMBER, license_text().encode(), date_time)
        for name, text in (extra or {}).items():
            _member(fmu, f"{LS_REF_DIR}/{name}", text.encode(), date_time)


def _write_fmu_with_reference(fmi_version: int, src: Path, gen: Path, generated: dict[str, str],
                              binary: Path, fmu_path: Path, date_time) -> None:
    """The FMU, then its default experiment run by its own binary, then the FMU again with
    that result and its FMI-LS-REF manifest under extra/."""
    from .reference import default_experiment_result

    _write_fmu(fmi_version, src, gen, generated, binary, fmu_path, date_time)
    try:
        result = default_experiment_result(fmu_path)
    except Exception as exc:  # the binary just built does not run: a build error, not a traceback
        raise FmuBuildError(f"the FMI {fmi_version} plant FMU built but its default experiment failed: {exc}") \
            from None
    _write_fmu(fmi_version, src, gen, generated, binary, fmu_path, date_time,
               extra={"fmi-ls-manifest.xml": generated["fmi-ls-manifest.xml"], REFERENCE_RESULT: result})


def build_plant_fmus(build_dir: str | Path | None = None, force: bool = False,
                     source_dir: str | Path | None = None,
                     vehicle: str | Path | None = None) -> dict[int, Path]:
    """Build sqs_plant_fmi2.fmu and sqs_plant_fmi3.fmu into `build_dir` (default_build_dir()).

    Skipped when both FMUs exist and the stamp matches, unless `force`. `source_dir` overrides
    the C source directory and `vehicle` the vehicle TOML (parameter start values).
    Raises FmuBuildError (no gcc, compile error with gcc's output after the first line).
    """
    out = Path(build_dir) if build_dir is not None else default_build_dir()
    src, toml = _resolve(source_dir, vehicle)
    generated = generate_files(src, load_vehicle(toml))
    stamp = _stamp(src, toml, generated)
    paths = {version: out / name for version, name in FMU_NAMES.items()}
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FmuBuildError(f"cannot create the FMU build directory {out}: {exc.strerror}") from None
    with build_lock(out):
        if not force and _up_to_date(out, stamp):
            return paths
        with tempfile.TemporaryDirectory(prefix=".building-", dir=out) as tmp:
            work = Path(tmp)
            gen = work / GENERATED_DIR_NAME
            gen.mkdir()
            when, date_time = generation_time()
            generated = generate_files(src, load_vehicle(toml), generated_at=when)  # the stamp's, dated
            for name, text in generated.items():
                (gen / name).write_text(text, encoding="utf-8")
            for version in FMU_NAMES:
                binary = work / f"fmi{version}" / f"{MODEL_IDENTIFIER}.so"
                binary.parent.mkdir()
                _compile(version, src, gen, binary)
                _write_fmu_with_reference(version, src, gen, generated, binary, work / FMU_NAMES[version], date_time)
            (out / STAMP_NAME).unlink(missing_ok=True)  # stale until everything is in place
            for version, name in FMU_NAMES.items():
                os.replace(work / name, paths[version])
            shutil.rmtree(out / GENERATED_DIR_NAME, ignore_errors=True)
            os.replace(gen, out / GENERATED_DIR_NAME)  # for inspection; not in git
            (work / "stamp").write_text(stamp + "\n", encoding="utf-8")
            os.replace(work / "stamp", out / STAMP_NAME)
    return paths


def ensure_plant_fmu(fmi_version: int = 2, build_dir: str | Path | None = None,
                     source_dir: str | Path | None = None, vehicle: str | Path | None = None) -> Path:
    """Path of the plant FMU for `fmi_version` (2 or 3), rebuilt only when missing or stale."""
    if fmi_version not in FMU_NAMES:
        raise FmuBuildError(f"fmi_version must be 2 or 3, got {fmi_version!r}")
    return build_plant_fmus(build_dir, force=False, source_dir=source_dir, vehicle=vehicle)[fmi_version]
