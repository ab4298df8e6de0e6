"""summary.json has a schema (`cosim.summary_schema`, every section in
`sqs_cosim.bridge.summary_schema`): a real run of each mode writes every key its mode and
conditions require, no key the schema does not declare, each of its declared type; a
producer that adds a key without declaring it is caught; docs/results.md is the schema's
own table."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest
from conftest import CRASH_VARIABLE
from mavlink_tools import PYTHON

from sqs_cosim.bridge.summary_schema import SECTIONS, table
from sqs_cosim.cli import main
from sqs_cosim.cosim import observers
from sqs_cosim.cosim.run_summary import CONTROLLER_SECTION
from sqs_cosim.cosim.summary_schema import Key, Section, problems

ROOT = Path(__file__).resolve().parent.parent
FINISHED = {"finished", "reported"}  # a run that ended by itself, with the controller's report


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def _in_process(out: Path, *args: str) -> dict:
    assert main(["run", "--in-process", "--duration", "1", "--no-plots", "--out", str(out), *args]) == 0
    return _summary(out)


def _launched(out: Path, *args: str, code: int = 0, env=None) -> dict:
    run = subprocess.run(PYTHON + ["run", "--no-plots", "--out", str(out), *args], capture_output=True, text=True,
                         timeout=180, env=env)
    assert run.returncode == code, run.stderr[-2000:]
    return _summary(out)


@pytest.fixture(scope="module")
def in_process_run(tmp_path_factory) -> dict:
    return _in_process(tmp_path_factory.mktemp("in_process") / "out")


def test_an_in_process_run_writes_the_schema(in_process_run):
    assert problems(in_process_run, SECTIONS, FINISHED) == []
    assert "realtime_factor" not in in_process_run  # a key with a condition the run did not meet


def test_a_paced_in_process_run_writes_the_schema(tmp_path):
    summary = _in_process(tmp_path / "out", "--realtime", "5")
    assert problems(summary, SECTIONS, FINISHED | {"paced"}) == []
    assert summary["realtime_factor"] == 5.0 and isinstance(summary["overruns"], int)


@pytest.mark.processes
def test_a_lockstep_run_writes_the_schema(tmp_path):
    summary = _launched(tmp_path / "out", "--duration", "1")
    assert summary["mode"] == "mavlink-lockstep"
    assert problems(summary, SECTIONS, FINISHED | {"launched"}) == []


@pytest.mark.processes
def test_a_realtime_run_writes_the_schema(tmp_path):
    summary = _launched(tmp_path / "out", "--duration", "2", "--realtime", "4")
    assert summary["mode"] == "mavlink-realtime"
    assert problems(summary, SECTIONS, FINISHED | {"launched", "paced"}) == []
    assert "failsafe_steps" in summary["link"]  # the real-time proxy's keys


@pytest.mark.processes
def test_an_ardusub_run_writes_the_schema(tmp_path):
    summary = _launched(tmp_path / "out", "--autopilot", "ardusub", "--duration", "2", "--realtime", "4")
    assert summary["mode"] == "ardusub-manual_control"
    # SITL paces it, not the plant; our emulation writes the ardusub section and its end of the link
    assert problems(summary, SECTIONS, FINISHED | {"launched", "sitl", "emulated"}) == []
    # A real ArduSub binary reports neither: such a summary still meets the schema.
    real = {k: v for k, v in summary.items() if k != "ardusub"} | {
        "link": {k: v for k, v in summary["link"].items() if k == "controller"}}
    assert problems(real, SECTIONS, FINISHED | {"launched", "sitl"}) == []
    assert problems(real, SECTIONS, FINISHED | {"launched", "sitl", "emulated"}) != []
    assert summary["ardusub"]["quantization"]["controller"] == summary["link"]["controller"]["quantization"]
    # One saturation count, the law's: the station's, at the top (the plant's side saw no output: null)
    assert isinstance(summary["saturated_steps"], int) and "saturated_steps" not in summary["link"]["controller"]
    assert "saturated_steps" not in summary["ardusub"]["quantization"]["controller"]  # its clipping is clipped_steps


def test_the_launcher_puts_the_stations_saturation_count_where_the_plant_had_none(tmp_path):
    from sqs_cosim.bridge.launch_summary import _merge_report

    ardusub = {"saturated_steps": None, "ardusub": {}}
    _merge_report(ardusub, {"saturated_steps": 7, "quantization": {"clipped_steps": 3}})
    assert ardusub["saturated_steps"] == 7 and "saturated_steps" not in ardusub["link"]["controller"]
    generic = {"saturated_steps": 2}
    _merge_report(generic, {"saturated_steps": 7})
    assert generic["saturated_steps"] == 2  # the plant's own count, from the controller's diagnostics, stands


@pytest.mark.processes
def test_a_plant_whose_controller_never_comes_writes_the_schema(tmp_path):
    """`sqs-cosim plant` alone: the run ends incomplete before its first period."""
    out = tmp_path / "out"
    run = subprocess.run(PYTHON + ["plant", "--link", "udp:127.0.0.1:0", "--out", str(out), "--no-plots",
                                   "--duration", "1", "--connect-timeout-s", "0.3"],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 1, run.stderr[-2000:]
    summary = _summary(out)
    assert summary["complete"] is False and "no HEARTBEAT" in summary["reason"] and summary["steps"] == 0
    assert problems(summary, SECTIONS, {"finished"}) == []
    assert "adaptation" not in summary  # only the controller's report has it


@pytest.mark.processes
def test_a_run_whose_plant_crashed_writes_the_schema(crashing_fmu, tmp_path):
    """The plant dies of SIGSEGV at t = 1 s: its summary is the one of the start, and the
    launcher adds what it knows; no key of a finished run is required."""
    summary = _launched(tmp_path / "out", "--fmu", str(crashing_fmu), "--duration", "3", code=1,
                        env=os.environ | {CRASH_VARIABLE: "1"})
    assert summary["reason"] == "plant process died (killed by SIGSEGV)"
    assert problems(summary, SECTIONS, {"launched", "reported", "plant died"}) == []
    assert "steps" not in summary and summary["processes"]["plant"]["died"] == "killed by SIGSEGV"


# -- what the check catches ----------------------------------------------------------------------

def test_a_key_added_by_a_producer_without_declaring_it_is_caught(tmp_path, monkeypatch):
    """A producer that writes a key past its Section (here the recorder) makes a real run fail the check."""
    metrics = observers.TrackingRecorder.metrics
    monkeypatch.setattr(observers.TrackingRecorder, "metrics", lambda self: metrics(self) | {"planted_m": 1.0})
    summary = _in_process(tmp_path / "out")
    assert summary["planted_m"] == 1.0
    assert problems(summary, SECTIONS, FINISHED) == [
        "planted_m: not declared for mode in-process (declare it in its producer's Section)"]


def test_a_section_refuses_to_build_a_key_it_does_not_declare():
    with pytest.raises(TypeError, match="does not declare"):
        observers.RECORDER_SECTION.part(planted_m=1.0)
    with pytest.raises(TypeError, match="lacks"):
        observers.RECORDER_SECTION.values(saturated_steps=0)
    with pytest.raises(TypeError, match="does not declare"):  # and a nested object its fields
        CONTROLLER_SECTION.keys[1].build(planted=1)


def test_nested_keys_types_and_missing_keys_are_caught(in_process_run):
    summary = json.loads(json.dumps(in_process_run))
    summary["adaptation"]["planted"] = 0
    summary["plant_start"]["eta0"] = "not an array"
    summary["steps"] = 1.5
    del summary["gamma"]
    assert sorted(problems(summary, SECTIONS, FINISHED)) == [
        "adaptation.planted: not declared for mode in-process (declare it in its producer's Section)",
        "gamma: missing (declared for mode in-process)",
        "plant_start.eta0: string 'not an array', declared array",
        "steps: number 1.5, declared integer",
    ]


def test_a_key_of_another_mode_is_caught(in_process_run):
    assert problems(in_process_run | {"processes": {}}, SECTIONS, FINISHED) == [
        "processes: not declared for mode in-process (declare it in its producer's Section)"]


def test_a_declaration_with_an_unknown_type_or_condition_fails_at_once():
    with pytest.raises(ValueError, match="unknown type"):
        Key("x", "float", "", "a number")
    with pytest.raises(ValueError, match="unknown condition"):
        Key("x", "number", "", "a number", when=frozenset({"sometimes"}))
    with pytest.raises(ValueError, match="no meaning"):
        Section("p", "b", (Key("x", "number", "", ""),))


def test_no_top_level_key_is_declared_twice_for_one_mode():
    """Two producers may share an object (`link`), not a plain key."""
    seen: dict[tuple[str, str], str] = {}
    for section in SECTIONS:
        for key in section.keys:
            for mode in key.modes:
                other = seen.setdefault((mode, key.name), section.producer)
                assert other == section.producer or key.type == "object", (key.name, mode, other)


# -- the docs ------------------------------------------------------------------------------------

BEGIN, END = "<!-- begin: python -m sqs_cosim.bridge.summary_schema -->\n", "<!-- end of the generated table -->"


def test_docs_results_is_the_schemas_table():
    text = (ROOT / "docs" / "results.md").read_text(encoding="utf-8")
    assert BEGIN in text and END in text
    generated = text.split(BEGIN, 1)[1].split(END, 1)[0]
    assert generated.strip() == table().strip(), \
        "docs/results.md is stale: paste the output of python -m sqs_cosim.bridge.summary_schema between its markers"


def test_the_pages_that_describe_summary_json_link_the_table():
    for page in ("README.md", "experiments.md", "mavlink-hil.md"):
        assert "results.md" in (ROOT / "docs" / page).read_text(encoding="utf-8"), page


def test_the_keys_a_sweep_reads_are_declared():
    """cases.csv's figures are summary keys of an in-process run (a sweep's case)."""
    from sqs_cosim.sweep.task import FIGURES, failed_figures

    declared = {key.name for section in SECTIONS for key in section.keys if "in-process" in getattr(key, "modes", ())}
    assert set(FIGURES) <= declared
    assert set(failed_figures("x")) == set(FIGURES)
