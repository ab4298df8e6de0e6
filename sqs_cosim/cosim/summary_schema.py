"""summary.json's schema: the keys each producer puts in, with type, unit and meaning.

Each producer (the experiment, the plant, the run's outcome, pacing, the recorder, the
controller, the link, the emulated ArduSub, the launcher) declares one `Section` next to the
code that fills it, and builds its values through `Section.values`, which refuses a key the
section does not declare: a key cannot be added without being declared. `problems` holds a
written summary.json to the sections (the tests, on a real run of each mode); `markdown`
renders them as the table of docs/results.md.

Types are JSON Schema's names ("integer", "number", "string", "boolean", "array", "object",
"null"), joined by "|" where a key may take either.

Where a key is present is said by two fields. `modes`: the mode families that may write it.
`when`: the conditions under which a run of such a mode must write it (all of them), from
`CONDITIONS`; a key whose conditions the run does not meet may be absent.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Iterable, Iterator, Union

# The mode families (summary.json's `mode`; the ArduSub profile's carries the input after "ardusub-").
IN_PROCESS = "in-process"
LOCKSTEP = "mavlink-lockstep"
REALTIME = "mavlink-realtime"
ARDUSUB = "ardusub"
SITL_JSON = "sitl-json"  # the plant behind ArduPilot SITL's JSON physics link (bridge/sitl)
IN_SYSTEM = "in-system"  # a plant that holds its own controller, no controller of ours (`tracking_run.InSystemMode`)
ALL_MODES = frozenset({IN_PROCESS, LOCKSTEP, REALTIME, ARDUSUB, SITL_JSON, IN_SYSTEM})
GENERIC = frozenset({LOCKSTEP, REALTIME})   # the generic MAVLink profile
MAVLINK = GENERIC | {ARDUSUB}                # every mode with a link

# What else decides whether a key is there.
CONDITIONS = {
    "finished": "the run's process lived to write its outcome (not killed, not crashed in native code)",
    "paced": "the run was paced to the wall clock (--realtime, and the in-process emulated ArduSub's runs)",
    "sitl": "the plant ran behind SITL's JSON link (plant --sitl ardupilot, run --autopilot ardusub)",
    "launched": "started by `sqs-cosim run`, whose launcher merges in the two processes' exits and placement",
    "reported": "the controller's own report is in: always in process; in a MAVLink mode, when the launcher "
                "found the controller's report (controller.json)",
    "gcs": "with --gcs",
    "plant died": "the plant process died, and so ended the run",
    "controller died": "the controller process died, and so ended the run",
    "ardusub died": "ArduSub SITL (or its emulation) died, and so ended the run",
    "link failed": "the controller's link failed as the run ended",
    "disarm unconfirmed": "the ArduSub station's disarm got no COMMAND_ACK, or no disarmed heartbeat after it",
    "emulated": "ArduSub was our emulation, which reports its side (not the real binary of --ardusub-sitl)",
}

JSON_TYPES = ("integer", "number", "string", "boolean", "array", "object", "null")


def mode_family(mode: str) -> str:
    """The family of a summary's `mode` ("ardusub-manual_control" is "ardusub")."""
    return ARDUSUB if mode == ARDUSUB or mode.startswith(ARDUSUB + "-") else mode


@dataclasses.dataclass(frozen=True)
class Key:
    """One key: `fields` declares an object's own keys; None leaves its content undeclared
    (a copy of an input table, whose keys are the input's)."""

    name: str
    type: str
    unit: str
    meaning: str
    modes: frozenset[str] = ALL_MODES
    when: frozenset[str] = frozenset()
    fields: tuple["Entry", ...] | None = None

    def __post_init__(self) -> None:  # a bad declaration fails at import, in every test
        for name in self.type.split("|"):
            if name not in JSON_TYPES:
                raise ValueError(f"summary key {self.name!r}: unknown type {name!r}")
        if not self.when <= CONDITIONS.keys():
            raise ValueError(f"summary key {self.name!r}: unknown condition in {sorted(self.when)}")
        if not self.modes <= ALL_MODES:
            raise ValueError(f"summary key {self.name!r}: unknown mode in {sorted(self.modes)}")
        if self.fields is not None and "object" not in self.type.split("|"):
            raise ValueError(f"summary key {self.name!r}: fields on a {self.type}")
        if not self.meaning:
            raise ValueError(f"summary key {self.name!r}: no meaning")

    def build(self, **values: Any) -> dict[str, Any]:
        """This object's value from its fields, in declared order; an undeclared field is a
        TypeError (fields are left out where their mode or condition does not hold)."""
        declared = [key.name for key in _flat(self.fields or ())]
        unknown = [name for name in values if name not in declared]
        if unknown:
            raise TypeError(f"summary key {self.name!r} does not declare {unknown}: declare each key in "
                            f"its producer's Section, with type, unit and meaning")
        return {name: values[name] for name in declared if name in values}


@dataclasses.dataclass(frozen=True)
class Group:
    """Keys that several objects share (what every MAVLink endpoint counts), declared once."""

    name: str
    meaning: str
    keys: tuple[Key, ...]


Entry = Union[Key, Group]


def _flat(entries: Iterable[Entry]) -> Iterator[Key]:
    for entry in entries:
        if isinstance(entry, Group):
            yield from entry.keys
        else:
            yield entry


@dataclasses.dataclass(frozen=True)
class Section:
    """The keys one producer puts at the top of summary.json; `builder`: the code that fills them."""

    producer: str
    builder: str
    keys: tuple[Entry, ...]

    def names(self) -> tuple[str, ...]:
        return tuple(key.name for key in _flat(self.keys))

    def values(self, **values: Any) -> dict[str, Any]:
        """All the section's entries of a summary, in declared order. A key the section does
        not declare is a TypeError (as an unknown argument is), and so is a missing one."""
        missing = [key.name for key in _flat(self.keys) if key.name not in values]
        if missing:
            raise TypeError(f"summary section {self.producer!r} ({self.builder}) lacks {missing}")
        return self.part(**values)

    def part(self, **values: Any) -> dict[str, Any]:
        """Some of the section's entries (those a producer fills at another time than the
        rest), in declared order; an undeclared key is a TypeError."""
        keys = list(_flat(self.keys))
        declared = {key.name for key in keys}
        unknown = [name for name in values if name not in declared]
        if unknown:
            raise TypeError(f"summary section {self.producer!r} ({self.builder}) does not declare {unknown}: "
                            f"declare each key in its Section, with type, unit and meaning")
        return {key.name: values[key.name] for key in keys if key.name in values}


# -- checking a written summary -------------------------------------------------------------

def _type_of(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "number"
    if isinstance(value, str):
        return "string"
    if isinstance(value, list):
        return "array"
    if isinstance(value, dict):
        return "object"
    return type(value).__name__


def _accepts(declared: str, value: Any) -> bool:
    actual = _type_of(value)
    allowed = declared.split("|")
    return actual in allowed or (actual == "integer" and "number" in allowed)  # a number may be written whole


def _level(entries: Iterable[Entry], family: str) -> dict[str, list[Key]]:
    """The declarations of one object's keys that apply to a mode family, by name (a key
    such as `link` may be declared by several producers, each with its own fields)."""
    found: dict[str, list[Key]] = {}
    for key in _flat(entries):
        if family in key.modes:
            found.setdefault(key.name, []).append(key)
    return found


def _check(values: dict[str, Any], entries: Iterable[Entry], family: str, conditions: frozenset[str],
           path: str, out: list[str]) -> None:
    declared = _level(entries, family)
    for name, value in values.items():
        where = path + name
        keys = declared.get(name)
        if not keys:
            out.append(f"{where}: not declared for mode {family} (declare it in its producer's Section)")
            continue
        if not any(_accepts(key.type, value) for key in keys):
            out.append(f"{where}: {_type_of(value)} {value!r:.60}, declared {' or '.join(k.type for k in keys)}")
            continue
        if isinstance(value, dict) and any(key.fields is not None for key in keys):
            # A field is required only where the declaration that holds it is: `link.url` is
            # the plant's, required when the plant finished, not when only the launcher wrote `link`.
            fields = [dataclasses.replace(field, when=field.when | key.when)
                      for key in keys if key.fields is not None for field in _flat(key.fields)]
            _check(value, fields, family, conditions, where + ".", out)
    for name, keys in declared.items():
        if name not in values and any(key.when <= conditions for key in keys):
            out.append(f"{path}{name}: missing (declared for mode {family}"
                       + (f" when {', '.join(sorted(keys[0].when))})" if keys[0].when else ")"))


def problems(summary: dict[str, Any], sections: Iterable[Section], conditions: Iterable[str]) -> list[str]:
    """What in a written summary (json.load of summary.json) disagrees with the sections, for
    a run that met `conditions` (names of `CONDITIONS`): keys not declared for its mode,
    keys missing that its mode and conditions require, values not of their declared type."""
    conditions = frozenset(conditions)
    unknown = conditions - CONDITIONS.keys()
    if unknown:
        raise ValueError(f"unknown conditions {sorted(unknown)}")
    family = mode_family(str(summary.get("mode", "")))
    if family not in ALL_MODES:
        return [f"mode: {summary.get('mode')!r} is no mode of the schema"]
    out: list[str] = []
    _check(summary, [entry for section in sections for entry in section.keys], family, conditions, "", out)
    return out


# -- the docs table ---------------------------------------------------------------------------

_MODE_NAMES = ((ALL_MODES, "all"), (MAVLINK, "MAVLink"), (GENERIC, "generic MAVLink"))


def _modes_text(modes: frozenset[str]) -> str:
    for family, text in _MODE_NAMES:
        if modes == family:
            return text
    return ", ".join(sorted(modes))


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _rows(entries: Iterable[Entry], path: str, producer: str, groups: dict[str, Group],
          when: frozenset[str] = frozenset()) -> Iterator[str]:
    """Rows of the keys under `path`; `when`: the conditions of the object that holds them."""
    for entry in entries:
        if isinstance(entry, Group):
            groups.setdefault(entry.name, entry)
            yield f"| `{path}*` | | | | {producer} | the {entry.name} ([below](#{_anchor(entry.name)})) |"
            continue
        key = entry
        conditions = key.when | when
        present = _modes_text(key.modes) + (f" ({', '.join(sorted(conditions))})" if conditions else "")
        yield (f"| `{path}{key.name}` | {_cell(key.type)} | {key.unit} | {present} | {producer} | "
               f"{_cell(key.meaning)} |")
        if key.fields is not None:
            yield from _rows(key.fields, f"{path}{key.name}.", producer, groups, conditions)


def _anchor(heading: str) -> str:
    return "".join(c for c in heading.lower().replace(" ", "-") if c.isalnum() or c in "-_")


HEADER = ("| key | type | unit | present in | producer | meaning |\n"
          "|---|---|---|---|---|---|")


def markdown(sections: Iterable[Section]) -> str:
    """The conditions, the table of every key, then one table per shared group of keys."""
    groups: dict[str, Group] = {}
    lines = [f"- *{name}*: {meaning};" for name, meaning in CONDITIONS.items()]
    lines[-1] = lines[-1][:-1] + "."
    lines += ["", HEADER]
    for section in sections:
        lines += _rows(section.keys, "", section.producer, groups)
    for group in groups.values():
        lines += ["", f"### {group.name[0].upper()}{group.name[1:]}", "", group.meaning, "", HEADER]
        lines += _rows(group.keys, "", "(where it is used)", {})
    return "\n".join(lines) + "\n"
