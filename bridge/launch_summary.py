"""What the launcher of a MAVLink run (`sqs-cosim run`) adds to the plant's summary.json:
its section (`processes`, `cpu_affinity`, and the controller's report under
`link.controller`), and the merge that puts the controller's report (controller.json) where
the sections declare its parts: the controller's own keys (`tracking_run.CONTROLLER_SECTION`)
at the top, the rest under `link.controller`, and, in the ArduSub profile, the station's input
counters beside the vehicle's and its count of the law's saturated steps as `saturated_steps`."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ..cosim.observers import SATURATED_STEPS
from ..cosim.run_summary import CONTROLLER_SECTION, MODE_SECTION, RUN_SECTION
from ..cosim.summary import ENDED_EARLY, RUNNING, write_summary
from ..cosim.summary_schema import ARDUSUB, MAVLINK, Key, Section
from .ardusub.summary import STATION_FIELDS
from .link_summary import CONTROLLER_FIELDS

_M, _LAUNCHED, _REPORTED = frozenset(MAVLINK), frozenset({"launched"}), frozenset({"reported"})


def _process(side: str, meaning: str) -> Key:
    return Key(side, "object", "", meaning, modes=_M, fields=(
        Key("exit", "integer", "", "its exit status (negative: killed by that signal)", modes=_M),
        Key("died", "string", "", "how it died", modes=_M, when=frozenset({f"{side} died"})),
    ))


PROCESSES_KEY = Key("processes", "object", "", "how each of the two processes exited", modes=_M, when=_LAUNCHED,
                    fields=(_process("plant", "the plant process"),
                            _process("controller", "the controller process (once started)"),
                            Key("ardusub", "object", "", "ArduSub SITL or its emulation, between the two (the "
                                "ArduSub profile; once started)", modes=frozenset({ARDUSUB}), fields=(
                                Key("exit", "integer", "", "its exit status (negative: killed by that signal)",
                                    modes=frozenset({ARDUSUB})),
                                Key("died", "string", "", "how it died", modes=frozenset({ARDUSUB}),
                                    when=frozenset({"ardusub died"})),
                            ))))
CPU_AFFINITY_KEY = Key("cpu_affinity", "object", "", "where the processes were allowed to run", modes=_M,
                       when=_LAUNCHED, fields=(
    Key("plant_and_controller", "integer|null", "", "the CPU the plant and the controller shared; null: not pinned",
        modes=_M),
    Key("result_writer", "string|null", "", "the CPUs left to the plant's result writer (a list such as 0,2-3); "
        "null: not pinned", modes=_M),
))
LINK_CONTROLLER_KEY = Key("controller", "object", "", "the controller's end of the link: its counters, steps and "
                          "why it stopped (controller.json, less the controller's own keys)", modes=_M,
                          fields=CONTROLLER_FIELDS + STATION_FIELDS)

LAUNCH_SECTION = Section("launcher", "bridge/launch_summary.merge_results", (
    Key("link", "object", "", "(the launcher's part of it)", modes=_M, when=_REPORTED, fields=(LINK_CONTROLLER_KEY,)),
    PROCESSES_KEY,
    CPU_AFFINITY_KEY,
))


def _plant_summary(path: Path, mode: str) -> dict[str, Any]:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return MODE_SECTION.values(mode=mode) | RUN_SECTION.part(complete=False, reason="the plant wrote no summary")


def _controller_report(path: Path) -> dict[str, Any] | None:
    """controller.json, once: the file is removed (None if there is none, or it is not JSON)."""
    if not path.exists():
        return None
    try:
        report = json.loads(path.read_text(encoding="utf-8"))
    except ValueError:
        report = None
    path.unlink()
    return report


def _merge_report(summary: dict[str, Any], report: dict[str, Any]) -> None:
    """The controller's own keys to the top, where the in-process controller writes them; the
    rest is its end of the link; the station's input counters also beside the vehicle's."""
    own = {name: report.pop(name) for name in CONTROLLER_SECTION.names() if name in report}
    summary.update(CONTROLLER_SECTION.part(**own))
    saturated = report.pop(SATURATED_STEPS, None)  # the ArduSub station's: the plant's side cannot count it
    if summary.get(SATURATED_STEPS, 0) is None and saturated is not None:
        summary[SATURATED_STEPS] = saturated
    if "ardusub" in summary and "quantization" in report:
        summary["ardusub"].setdefault("quantization", {})["controller"] = report["quantization"]
    summary.setdefault("link", {})[LINK_CONTROLLER_KEY.name] = report  # what it reports is the bridge's to say


def _controller_limit(summary: dict[str, Any], report: dict[str, Any]) -> None:
    """A limit only the controller saw (its view of the state: a real vehicle's, or the
    station's with sensor noise) ends the run as much as the plant's own would."""
    if report.get("limit") and summary.get("complete"):
        summary.update(RUN_SECTION.part(complete=False, reason=report["reason"], limit=report["limit"]))


def _merge_ardusub(summary: dict[str, Any], path: Path | None, mode: str) -> None:
    """The ArduSub profile: the plant ran behind SITL's JSON link (its summary's mode sitl-json);
    the run's mode is the profile's, and the emulation's report (ardusub.json: `mode`, `ardusub`
    and its link's counters) is merged in, once (the file is removed). Real SITL writes none."""
    summary["mode"] = mode
    if path is None or not path.exists():
        return
    try:
        report = json.loads(path.read_text(encoding="utf-8"))
    except ValueError:
        report = {}
    path.unlink()
    summary.update({k: v for k, v in report.items() if k != "mode" or report.get("ardusub", {}).get("input")})


def merge_results(summary_path: Path, report_path: Path, mode: str, codes: dict[str, int],
                  died: tuple[str, str] | None, interrupted: str, placement: dict[str, Any],
                  ardusub_report: Path | None = None) -> dict[str, Any]:
    """summary.json with the controller's report and each process's exit merged in, written
    back; `mode`: the summary's mode if the plant wrote none; `died`: (side, why) of a process
    that died; `interrupted`: the launcher's own reason, if a signal stopped it."""
    summary = _plant_summary(summary_path, mode)
    if ardusub_report is not None:
        _merge_ardusub(summary, ardusub_report, mode)
    report = _controller_report(report_path)
    if report is not None:
        _merge_report(summary, report)
        _controller_limit(summary, report)
    processes = {side: dict(exit=code) for side, code in codes.items()}
    summary.update(LAUNCH_SECTION.part(processes=PROCESSES_KEY.build(**processes),
                                       cpu_affinity=CPU_AFFINITY_KEY.build(**placement)))
    if died is not None:
        side, why = died
        summary.update(RUN_SECTION.part(complete=False, reason=f"{side} process died ({why})"))
        summary["processes"][side]["died"] = why
    elif interrupted:
        summary["complete"] = False
        if summary.get("reason") in (None, "", RUNNING, ENDED_EARLY):  # keep the plant's own, more exact reason
            summary["reason"] = interrupted
    write_summary(summary_path, summary)
    return summary
