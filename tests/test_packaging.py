"""Every Python package of the source tree ships in the distribution (pyproject lists them
by hand because the plant's C sources are mapped in from fmus/plant)."""

import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def test_every_package_is_listed_in_pyproject():
    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(setuptools["packages"])
    folders = {"sqs_cosim": "sqs_cosim"} | setuptools["package-dir"]  # package -> its folder
    found = {
        ".".join((package, *init.parent.relative_to(ROOT / folder).parts))
        for package, folder in folders.items() if package != "sqs_cosim.plant.c_sources"
        for init in (ROOT / folder).rglob("__init__.py")
    }
    assert found <= listed, f"add to pyproject [tool.setuptools] packages: {sorted(found - listed)}"
    assert {"sqs_cosim.plant.c_sources", "sqs_cosim.bridge"} <= listed
    assert {name.split(".")[0] for name in listed} == {"sqs_cosim"}  # no generic top-level package


@pytest.mark.processes  # pip wheel in a subprocess
def test_the_wheel_carries_every_c_source_an_installed_sqs_cosim_compiles(tmp_path):
    """An installed sqs-cosim (no checkout) builds its plant FMU and the controller's C step
    from sources shipped as package data: build a wheel offline and look inside."""
    import shutil
    import subprocess
    import sys
    import zipfile

    tree = tmp_path / "tree"
    for name in ("sqs_cosim", "bridge", "fmus/plant"):
        shutil.copytree(ROOT / name, tree / name, ignore=shutil.ignore_patterns("__pycache__", "build"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, tree / name)
    result = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                             "-w", str(tmp_path / "dist"), str(tree)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    (wheel,) = (tmp_path / "dist").glob("sqs_cosim-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for c_file in (ROOT / "fmus" / "plant").glob("*.[ch]"):
        assert f"sqs_cosim/plant/c_sources/{c_file.name}" in names
    for c_file in (ROOT / "sqs_cosim" / "controller" / "c_law").glob("*.[ch]"):
        assert f"sqs_cosim/controller/c_law/{c_file.name}" in names
    for c_file in (ROOT / "sqs_cosim" / "controller_fmu" / "c_sources").glob("*.[ch]"):
        assert f"sqs_cosim/controller_fmu/c_sources/{c_file.name}" in names
    assert "sqs_cosim/data/vehicles/bluerov2_heavy.toml" in names
    assert "sqs_cosim/bridge/launcher.py" in names
    # The only top-level package is sqs_cosim (the bridge ships inside it).
    tops = {name.split("/")[0] for name in names if not name.startswith("sqs_cosim-")}
    assert tops == {"sqs_cosim"}, tops
    assert not [name for name in names if name.endswith((".so", ".fmu"))]  # sources only
