"""The reference result a plant FMU ships (FMI-LS-REF, as the Reference-FMUs do): every
output over the FMU's default experiment, with default inputs, parameters and start values,
one row per communication step, in the FMI cross-check CSV convention (first column `time`),
computed by the FMU's own binary right after the build."""

from __future__ import annotations

from pathlib import Path

from ..fmu.slave import FmuSlave


def _number(value: float | int | bool) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, int):
        return str(value)
    return format(value, ".17g")  # exact round trip


def default_experiment_result(fmu_path: str | Path) -> str:
    """result CSV text of the FMU's default experiment (startTime, stopTime, stepSize)."""
    with FmuSlave(fmu_path, "reference") as slave:
        experiment = slave.model_description.defaultExperiment
        start, stop, step = (float(getattr(experiment, key)) for key in ("startTime", "stopTime", "stepSize"))
        outputs = [v.name for v in slave.model_description.modelVariables if v.causality == "output"]
        reals = [name for name in outputs if slave.variable(name).type in ("Real", "Float64")]
        slave.initialize(start)
        block = slave.real_block(reals)
        lines = [",".join(["time"] + outputs)]  # in the modelDescription's order
        steps = round((stop - start) / step)
        for k in range(steps + 1):
            time = start + k * step
            row = dict(zip(reals, (float(v) for v in slave.read(block))))
            lines.append(",".join([_number(round(time, 12))] + [
                _number(row[name] if name in row else slave.get_value(name)) for name in outputs]))
            if k < steps:
                slave.do_step(time, step)
    return "\n".join(lines) + "\n"
