"""What a run is asked to do, as values checked once where they are built: the experiment's
files (`load_run_experiment`), the plant (`PlantSource`) and the run's options (`RunOptions`).

Every caller builds them here: the command line from its flags, a sweep's worker from its
case, the MAVLink launcher's children from the plan the launcher hands them as JSON
(`to_json` / `from_json` go through the same constructors, so a child checks what the
launcher checked, the same way). `tracking_run.run_tracking` takes them as they are.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Callable

from .errors import ConfigError
from .experiment import Experiment, load_experiment
from .mapping.plant_mapping import PlantMapping, carried_mapping, load_mapping

OURS = "ours"  # our plant FMU, built from our C sources for the experiment's FMI version
FMU = "fmu"    # a given FMU file, through its mapping (None: the built-in mapping of our FMU)
SSP = "ssp"    # an SSP system of FMUs, through the mapping of its connectors
PLANT_KINDS = (OURS, FMU, SSP)



@dataclasses.dataclass(frozen=True)
class PlantNames:
    """How the plant's three settings are spelled where the user gives them: the command
    line's flags, or a sweep's plant keys; the messages name them so."""

    fmu: str
    ssp: str
    mapping: str

    def fmu_and_ssp(self) -> str:
        return f"{self.fmu} and {self.ssp} both name the plant; give one"

    def mapping_needs_plant(self) -> str:
        return (f"{self.mapping} needs {self.fmu}: the mapping describes that FMU's variables "
                f"(or {self.ssp}: a system's connectors)")

    def ssp_needs_mapping(self) -> str:
        return (f"{self.ssp} needs {self.mapping}: a mapping file that names the system's connectors "
                "(docs/swapping-fmus.md#systems-of-fmus-ssp)")


FLAGS = PlantNames("--fmu", "--ssp", "--mapping")
SWEEP_KEYS = PlantNames("plant.fmu", "plant.ssp", "plant.mapping")
FMU_AND_SSP = FLAGS.fmu_and_ssp()
MAPPING_NEEDS_PLANT = FLAGS.mapping_needs_plant()
SSP_NEEDS_MAPPING = FLAGS.ssp_needs_mapping()


@dataclasses.dataclass(frozen=True)
class PlantSource:
    """The plant of a run. Build it with `ours`, `fmu`, `ssp` or `choose_plant`; `mapping` may
    be given as a file (loaded here) or as a loaded `PlantMapping`, and is a `PlantMapping`
    (or None) once built. Holding the FMU to its mapping reads the FMU, so it is left to
    `run_setup.check_plant_source`, which runs before any file or process."""

    kind: str
    path: Path | None = None             # the FMU or SSP file, resolved; None: ours
    mapping: PlantMapping | None = None  # None: the built-in mapping of our FMU
    fmi_version: int | None = None       # ours only: 2 or 3

    def __post_init__(self) -> None:
        if self.kind not in PLANT_KINDS:
            raise ConfigError(f"plant kind must be one of {', '.join(PLANT_KINDS)}, got {self.kind!r}")
        mapping = self.mapping
        if isinstance(mapping, PlantMapping) and mapping.builtin:
            mapping = None
        # The combinations first: a wrong one is refused before any file is read.
        if self.kind == OURS:
            if mapping is not None:
                raise ConfigError(MAPPING_NEEDS_PLANT)
            if self.fmi_version not in (2, 3):
                raise ConfigError(f"our plant FMU is FMI 2 or 3, got fmi_version {self.fmi_version!r}")
            if self.path is not None:
                raise ConfigError("our plant FMU is built from our sources: it takes no path")
        else:
            if self.path is None:
                raise ConfigError(f"a plant of kind {self.kind!r} needs the path of its file")
            if self.fmi_version is not None:
                raise ConfigError("a given plant's FMI version is its own: fmi_version is for ours only")
            object.__setattr__(self, "path", Path(self.path).resolve())
            if self.kind == SSP and mapping is None:  # the mapping it carries (`sqs-cosim export system`'s)
                mapping = carried_mapping(self.path)
                if mapping is None:
                    raise ConfigError(SSP_NEEDS_MAPPING)
        if mapping is not None and not isinstance(mapping, PlantMapping):
            mapping = load_mapping(Path(mapping).resolve())
        if mapping is not None:
            mapping.require_complete()
        object.__setattr__(self, "mapping", mapping)

    @classmethod
    def ours(cls, fmi_version: int) -> "PlantSource":
        return cls(OURS, fmi_version=fmi_version)

    @classmethod
    def fmu(cls, path: Path | str, mapping: Path | str | PlantMapping | None = None) -> "PlantSource":
        return cls(FMU, path=Path(path), mapping=mapping)

    @classmethod
    def ssp(cls, path: Path | str, mapping: Path | str | PlantMapping | None) -> "PlantSource":
        return cls(SSP, path=Path(path), mapping=mapping)

    @property
    def user_given(self) -> bool:
        """A plant the user named (held to its mapping before the run), not ours."""
        return self.kind != OURS

    @property
    def holds_controller(self) -> bool:
        """The plant holds its own controller (its mapping reads its commands): it runs with none of ours."""
        return self.mapping is not None and self.mapping.holds_controller

    @property
    def mapping_carried(self) -> bool:
        """The mapping is the one the .ssp carries (no --mapping was given)."""
        return self.kind == SSP and self.mapping is not None and self.mapping.origin.startswith(f"{self.path.name} (")

    @property
    def ssp_scheme(self) -> str | None:
        """An SSP system's co-simulation scheme (its mapping's `[plant] ssp_scheme`)."""
        return self.mapping.ssp_scheme if self.kind == SSP else None

    def to_json(self) -> dict[str, Any]:
        return {"kind": self.kind, "path": None if self.path is None else str(self.path),
                "mapping": None if self.mapping is None or self.mapping_carried else self.mapping.origin,
                "fmi_version": self.fmi_version}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> "PlantSource":
        path = data.get("path")
        return cls(data["kind"], path=None if path is None else Path(path), mapping=data.get("mapping"),
                   fmi_version=data.get("fmi_version"))


def choose_plant(fmi_version: int, fmu: Path | None = None, ssp: Path | None = None,
                 mapping: Path | PlantMapping | None = None, names: PlantNames = FLAGS) -> PlantSource:
    """The plant of the --fmu / --ssp / --mapping flags, or a sweep case's plant keys (`names`
    spells them in the messages; neither: ours of `fmi_version`)."""
    if fmu is not None and ssp is not None:
        raise ConfigError(names.fmu_and_ssp())
    if fmu is None and ssp is None and mapping is not None and not (isinstance(mapping, PlantMapping) and mapping.builtin):
        raise ConfigError(names.mapping_needs_plant())  # before the mapping file is read
    if ssp is not None and mapping is None and carried_mapping(ssp) is None:
        raise ConfigError(names.ssp_needs_mapping())
    if ssp is not None:
        return PlantSource.ssp(ssp, mapping)
    if fmu is not None:
        return PlantSource.fmu(fmu, mapping)
    return PlantSource(OURS, mapping=mapping, fmi_version=fmi_version)


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """How the run skeleton runs: pacing, the progress line, what it writes, where its result
    writer runs, and what a stuck run does. The defaults here are the command line's."""

    realtime_factor: float | None = None  # None: as fast as possible (or lockstep); else wall time x factor
    progress: bool = True                  # the progress line on stderr
    plots: bool = True                     # tracking.png and errors.png (with result_csv)
    result_csv: bool = True                # False: the figures only, no result.csv (nor plots)
    design_file: Path | None = None        # a design from 'sqs-cosim design'; None: design now
    writer_cpus: frozenset[int] | None = None  # the result writer's CPUs (`sqs_cosim.cpu_affinity`)
    # when_stuck(summary): see `run_tracking`. Not part of a plan handed to another process.
    when_stuck: Callable[[dict[str, Any]], None] | None = dataclasses.field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        if self.realtime_factor is not None and not self.realtime_factor > 0:
            raise ConfigError(f"--realtime factor must be positive, got {self.realtime_factor}")
        if self.design_file is not None:
            object.__setattr__(self, "design_file", Path(self.design_file))
        if self.writer_cpus is not None:
            object.__setattr__(self, "writer_cpus", frozenset(int(cpu) for cpu in self.writer_cpus))

    @property
    def realtime(self) -> bool:
        return self.realtime_factor is not None

    def to_json(self) -> dict[str, Any]:
        return {"realtime_factor": self.realtime_factor, "progress": self.progress, "plots": self.plots,
                "result_csv": self.result_csv,
                "design_file": None if self.design_file is None else str(self.design_file),
                "writer_cpus": None if self.writer_cpus is None else sorted(self.writer_cpus)}

    @classmethod
    def from_json(cls, data: dict[str, Any], when_stuck=None) -> "RunOptions":
        return cls(**data, when_stuck=when_stuck)


def load_run_experiment(config: Path | None = None, duration_s: float | None = None) -> Experiment:
    """The experiment of `config` (None: the packaged helix), with `duration_s` applied."""
    experiment = load_experiment(config)
    if duration_s is not None:
        if not duration_s > 0:
            raise ConfigError(f"--duration must be positive, got {duration_s}")
        experiment = experiment.with_changes(duration_s=duration_s)
    return experiment
