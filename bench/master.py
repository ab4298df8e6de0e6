"""python -m bench master: the co-simulation master's overhead per step. Our `run_execution`
steps our plant FMU through `FmuPlant` with a constant-command controller slave and no
observer, against a bare hand-written loop over the same FMU through `FmuSlave` (write
inputs, doStep, read outputs: the cheapest stepping this FMU allows from Python), and fmpy's
list-based setReal/doStep/getReal for reference; same FMU, same 10 ms step, same commands,
alternating in rounds."""

from __future__ import annotations

import numpy as np

from sqs_cosim.cosim.execution import ConstantCommands, run_execution
from sqs_cosim.cosim.fmu_plant import COMMAND_NAMES, CURRENT_NAMES, QUATERNION_NAMES, THRUST_NAMES, FmuPlant
from sqs_cosim.cosim.timebase import Timebase
from sqs_cosim.plant.build import ensure_plant_fmu
from sqs_cosim.vehicle.kinematics import STATE_NAMES

from .loops import FmpyListLoop, FmuSlaveLoop
from .timing import alternate, report

STEP_S = 0.01
TARGET_RATIO = 1.3
BARE = "bare FmuSlave loop (write/doStep/read)"
MASTER = "run_execution (FmuPlant, constant commands)"
FMPY = "bare fmpy loop (setReal/doStep/getReal)"


class ContinuingPlant(FmuPlant):
    """FmuPlant whose FMU time runs on across the benchmark's chunks (each chunk is a new
    run_execution from 0; the FMU checks that its time is continuous). The one addition per
    step is charged to the master."""

    offset_s = 0.0

    def step(self, time_s: float, step_s: float) -> None:
        FmuPlant.step(self, time_s + self.offset_s, step_s)


def run(rounds: int, steps: int) -> int:
    path = ensure_plant_fmu(2)
    commands = np.array([0.2, 0.2, -0.2, -0.2, 0.0, 0.0, 0.0, 0.0])
    timebase = Timebase.from_seconds(STEP_S, STEP_S)
    controller = ConstantCommands(commands)
    outputs = STATE_NAMES + QUATERNION_NAMES + THRUST_NAMES  # what FmuPlant reads each step

    plant = ContinuingPlant(path, instance_name="master")
    inputs = COMMAND_NAMES + CURRENT_NAMES
    values = commands.tolist() + [0.0, 0.0, 0.0]
    bare_loop = FmuSlaveLoop(path, inputs, values, outputs, STEP_S)
    fmpy_loop = FmpyListLoop(path, inputs, values, outputs, STEP_S)

    def master(n: int) -> None:
        outcome = run_execution(plant, controller, timebase, n)
        if not outcome.complete:
            raise RuntimeError(f"the benchmark run failed: {outcome.reason}")
        plant.offset_s += n * STEP_S

    try:
        figures = alternate({BARE: bare_loop, MASTER: master, FMPY: fmpy_loop}, rounds, steps)
    finally:
        plant.close()
        bare_loop.close()
        fmpy_loop.close()
    ok = report(f"bench master: {len(COMMAND_NAMES) + len(CURRENT_NAMES)} inputs, doStep {STEP_S * 1e3:g} ms "
                f"(1 ms RK4 substeps), {len(outputs)} outputs per step; median of {rounds} rounds x {steps} steps",
                {BARE: figures[BARE], MASTER: figures[MASTER]}, BARE, TARGET_RATIO)
    print(f"  for reference, {FMPY}: {figures[FMPY]:.2f} us/step ({figures[FMPY] / figures[BARE]:.2f}x the bare loop)")
    return 0 if ok else 1
