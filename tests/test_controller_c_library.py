"""Building and loading the controller's C step (c_law/sqs_law.c). That its numbers are the
pure law's is tests/test_controller_law.py's `test_fast_step_equals_the_pure_law`."""

from __future__ import annotations

import ctypes

import pytest

from conftest import copy_c_sources
from sqs_cosim import cbuild
from sqs_cosim.controller import fast
from sqs_cosim.controller.c_library import build_law_library, load_law_library, source_dir
from sqs_cosim.errors import NativeBuildError, SqsCosimError


def test_the_library_is_built_once_per_source_and_rebuilt_when_it_changes(tmp_path):
    src = copy_c_sources(source_dir(), tmp_path / "src")
    out = tmp_path / "build"
    first = build_law_library(out, src)
    built_at = first.stat().st_mtime_ns
    assert build_law_library(out, src) == first and first.stat().st_mtime_ns == built_at
    with open(src / "sqs_law.c", "a") as handle:
        handle.write("/* a changed source */\n")
    second = build_law_library(out, src)
    assert second != first and second.is_file() and not first.exists()  # the old build is removed
    assert not list(out.glob(".building-*"))
    # What was built is a working law: the layout the Python mirror expects.
    sizes = (ctypes.c_int * 3)()
    ctypes.CDLL(str(second)).sqs_law_layout(sizes)
    assert tuple(sizes) == (ctypes.sizeof(fast.SqsLaw), ctypes.sizeof(fast.SqsLawState), fast.OUT_SIZE)


def test_a_compile_error_names_gcc_error_and_leaves_no_library(tmp_path):
    src = copy_c_sources(source_dir(), tmp_path / "src", "sqs_law.c", "this is not C;\n")
    out = tmp_path / "build"
    with pytest.raises(NativeBuildError) as info:
        build_law_library(out, src)
    first_line = str(info.value).splitlines()[0]
    assert first_line.startswith("gcc failed to compile the controller's C step:") and "error" in first_line
    assert not list(out.glob("*.so")) and not list(out.glob(".building-*"))


def test_missing_sources_and_missing_gcc_are_actionable_errors(tmp_path, monkeypatch):
    with pytest.raises(NativeBuildError, match=r"controller C source .*sqs_law.c is missing; reinstall"):
        build_law_library(tmp_path / "build", tmp_path / "empty")
    monkeypatch.setattr(cbuild.shutil, "which", lambda name: None)
    with pytest.raises(SqsCosimError, match="gcc not found on PATH; install it .* to build the controller's C step"):
        build_law_library(tmp_path / "build", source_dir())


def test_the_loaded_library_matches_the_python_mirror():
    library = load_law_library()
    assert load_law_library() is library  # loaded once per process
    fast._bind(library)  # raises if the struct layouts disagree
