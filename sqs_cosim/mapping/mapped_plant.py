"""The mapped plant slave: any FMI 2.0 or 3.0 plant FMU (co-simulation, or model exchange
through our fixed-step integrator) seen through the canonical plant interface, by way of a
mapping file. It has `FmuPlant`'s interface; `FmuPlant` stays the fast path for our own FMU.

Every conversion is a pure function (`conventions`, `thruster_input_values`); this class only
moves values between the FMU's buffers and the canonical arrays.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ConfigError, FmuError, SingularityError
from ..fmu.archive import preflight
from ..fmu.me_slave import MeSlave
from ..fmu.slave import FmuSlave
from ..vehicle.kinematics import (
    check_pitch,
    euler_to_quaternion,
    gravity_body,
    quaternion_to_euler,
    specific_force_body,
    unwrap_to,
)
from ..vehicle.params import N_THRUSTER_SLOTS, VehicleParams
from .check import check_mapping
from .conventions import (
    body_rates_to_euler_rates,
    body_vector_to_frd,
    body_velocity_to_world,
    euler_rates_to_body_rates,
    euler_rates_to_ned_frd,
    euler_to_ned_frd,
    heading_to_ned,
    quaternion_to_ned_frd,
    world_vector_to_ned,
    world_velocity_to_body,
)
from .plant_mapping import PlantMapping, ThrusterInputs
from .start import check_first_step, settle_initial_state
from .variable_units import UnitPlan, is_identity, to_fmu, unit_plan


def thruster_input_values(thrusters: ThrusterInputs, vehicle: VehicleParams, commands: np.ndarray,
                          conversion: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """The FMU's thruster inputs for 8 normalized commands: the command clipped to [-1, 1]
    (as our plant clamps it), as the mapped quantity (F = c_th Omega |Omega|, Omega = cmd omega_max),
    then gain * value + bias: `conversion` (`UnitPlan.gains`, the FMU's unit with scale and
    offset), or the mapping's scale and offset alone."""
    slots = np.asarray(thrusters.slots) - 1
    command = np.clip(np.asarray(commands, dtype=float)[slots], -1.0, 1.0)
    if thrusters.quantity == "command":
        value = command
    else:
        omega = command * vehicle.omega_max_rad_s
        value = omega if thrusters.quantity == "propeller_speed_rad_s" else vehicle.c_th_n_s2 * omega * np.abs(omega)
    gain, bias = conversion if conversion is not None else (thrusters.scale, thrusters.offset)
    return np.asarray(gain) * value + np.asarray(bias)  # per thruster, or one for all


def applied_thrust(vehicle: VehicleParams, commands: np.ndarray, slots) -> np.ndarray:
    """Thrust per canonical slot (N) of the clipped commands, zero where no thruster is mapped."""
    thrust = np.zeros(N_THRUSTER_SLOTS)
    index = np.asarray(slots) - 1
    omega = np.clip(np.asarray(commands, dtype=float)[index], -1.0, 1.0) * vehicle.omega_max_rad_s
    thrust[index] = vehicle.c_th_n_s2 * omega * np.abs(omega)
    return thrust


def start_values(mapping: PlantMapping, eta0: np.ndarray, nu0: np.ndarray,
                 units: UnitPlan | None = None) -> dict[str, float]:
    """The FMU's start values that carry the initial state (NED/FRD eta0, nu0), in the FMU's
    conventions, for the [start] roles the mapping has; velocities in the frames the mapping
    gives for its outputs, the heading as the yaw in the FMU's world frame; in the FMU's units
    (`units`, else the roles')."""
    world, body = mapping.world_frame, mapping.body_frame
    eta0, nu0 = np.asarray(eta0, dtype=float), np.asarray(nu0, dtype=float)
    values: dict[str, np.ndarray] = {"position": world_vector_to_ned(eta0[:3], world),
                                     "heading": np.array([heading_to_ned(eta0[5], world)])}
    if "euler" in mapping.start:
        values["euler"] = euler_to_ned_frd(eta0[3:], world, body)  # the map is its own inverse
    if "quaternion" in mapping.start:
        values["quaternion"] = quaternion_to_ned_frd(euler_to_quaternion(*eta0[3:]), world, body)
    if mapping.linear_velocity_frame == "body":
        values["linear_velocity"] = body_vector_to_frd(nu0[:3], body)
    else:
        values["linear_velocity"] = world_vector_to_ned(body_velocity_to_world(eta0, nu0[:3]), world)
    if mapping.angular_velocity_frame == "body":
        values["angular_velocity"] = body_vector_to_frd(nu0[3:], body)
    elif mapping.angular_velocity_frame == "world":
        values["angular_velocity"] = world_vector_to_ned(body_velocity_to_world(eta0, nu0[3:]), world)
    else:
        values["angular_velocity"] = euler_rates_to_ned_frd(body_rates_to_euler_rates(eta0, nu0[3:]), world, body)
    result: dict[str, float] = {}
    for role, names in mapping.start.items():
        role_values = list(values[role][:len(names)])
        if units is not None:
            role_values = to_fmu(role_values, *units.gains(f"start.{role}", len(names)))
        result.update({name: float(value) for name, value in zip(names, role_values)})
    return result


def mapping_problem(mapping: PlantMapping, problems: list[str], fmu_path: Path) -> ConfigError:
    check = f"sqs-cosim fmu check {fmu_path}" + ("" if mapping.builtin else f" --mapping {mapping.origin}")
    more = f" ({len(problems) - 1} more: run '{check}')" if len(problems) > 1 else ""
    return ConfigError(f"mapping {mapping.origin} does not fit {fmu_path.name}: {problems[0]}{more}")


class MappedPlant:
    """A third-party plant FMU behind the canonical interface (see `FmuPlant`).

    `source` is the FMU's path, or an already opened slave with `FmuSlave`'s interface and a
    `model_description` (an SSP system, `sqs_cosim.cosim.ssp_system.SspSystem`), which this plant
    then owns. After initialization the plant's state is settled against (eta0, nu0) by the
    mapping's [start] policy (`mapping_start`); `initial_state` says how."""

    def __init__(self, source, mapping: PlantMapping, vehicle: VehicleParams,
                 eta0: np.ndarray, nu0: np.ndarray, instance_name: str = "plant"):
        if isinstance(source, (str, Path)):
            path = Path(source)
            md, interface = preflight(path)
            problems = check_mapping(md, mapping)
            if problems:
                raise mapping_problem(mapping, problems, path)
            self.units = unit_plan(md, mapping)
            self.slave = FmuSlave(path, instance_name) if interface == "coSimulation" else \
                MeSlave(path, instance_name, step_s=mapping.model_exchange_step_s)
        else:
            self.slave = source
            path = Path(source.path)
            problems = check_mapping(source.model_description, mapping)
            if problems:
                source.close()
                raise mapping_problem(mapping, problems, path)
            self.units = unit_plan(source.model_description, mapping)
        self.mapping = mapping
        self.vehicle = vehicle
        self.eta = np.zeros(6)
        self.nu = np.zeros(6)
        self.quaternion = np.zeros(4)
        self.thrust_n = np.zeros(N_THRUSTER_SLOTS)
        self._commands = np.zeros(N_THRUSTER_SLOTS)
        self._previous_angles: np.ndarray | None = None
        self._first_step_check = False
        # Euler angles nobody gave a unit, taken in rad: angles in degrees read so reach the
        # pitch singularity within seconds (issue #23: 1.55 s), which must then point at units.
        self._unitless_angles = [n for n in mapping.outputs.get("euler", ()) if n in self.units.unitless]
        try:
            values = dict(mapping.parameters)
            values.update(start_values(mapping, eta0, nu0, self.units))
            self.slave.initialize(0.0, values)
            self._bind()
            self.slave.read(self._outputs)
            self._convert_outputs()
            self.initial_state = settle_initial_state(mapping, eta0, nu0, self.eta, self.nu, path.name)
        except BaseException:
            self.slave.close()
            raise
        if self.initial_state.late_outputs:  # else the state is the plant's, as reported
            self._start_from(self.initial_state.eta, self.initial_state.nu)
            self._first_step_check = True

    def _start_from(self, eta: np.ndarray, nu: np.ndarray) -> None:
        """The t = 0 sample the settled initial state gives (the outputs stay as they were)."""
        self.eta[:] = eta
        self.nu[:] = nu
        self.quaternion[:] = euler_to_quaternion(*eta[3:])
        self._previous_angles = self.eta[3:].copy()

    def _bind(self) -> None:
        m = self.mapping
        thrusters = m.thrusters.variables if m.thrusters is not None else ()
        inputs = list(thrusters) + list(m.current or ())
        self._n_thrusters = len(thrusters)
        self._slots = m.thrusters.slots if m.thrusters is not None else tuple(range(1, N_THRUSTER_SLOTS + 1))
        self._inputs = self.slave.real_block(inputs)
        self._thruster_units = tuple(np.array(a) for a in self.units.gains("inputs.thrusters", self._n_thrusters))
        current = self.units.gains("inputs.current", 3)
        self._current_units = None if is_identity(*current) else tuple(np.array(a) for a in current)
        outputs: list[str] = []
        gains: list[float] = []
        biases: list[float] = []
        self._slices: dict[str, slice] = {}
        for role, names in list(m.outputs.items()) + ([("thrust", m.thrust_outputs)] if m.thrust_outputs else []):
            self._slices[role] = slice(len(outputs), len(outputs) + len(names))
            outputs += names
            gain, bias = self.units.gains(f"outputs.{role}", len(names))
            gains += gain
            biases += bias
        self._outputs = self.slave.real_block(outputs)
        # Its own controller's commands: those of the last read, and whether a step's read gives the
        # commands the plant got over that step (its controller stepped first) or the next step's.
        self._own_commands = np.zeros(N_THRUSTER_SLOTS) if m.holds_controller else None
        fresh = getattr(self.slave, "fed_after_step", None)
        self._fresh_commands = bool(m.holds_controller and fresh is not None and fresh(m.outputs["commands"]))
        # The outputs in the roles' units: (FMU value - bias) / gain; skipped when every
        # variable is in its role's unit already, which keeps the FMU's bits as they are.
        self._output_units = None if is_identity(gains, biases) else (np.array(gains), np.array(biases))

    def _convert_outputs(self) -> None:
        m, v, s = self.mapping, self._outputs.values, self._slices
        if self._output_units is not None:
            v = (v - self._output_units[1]) / self._output_units[0]
        world, body = m.world_frame, m.body_frame
        self.eta[:3] = world_vector_to_ned(v[s["position"]], world)
        quaternion = quaternion_to_ned_frd(v[s["quaternion"]], world, body) if "quaternion" in s else None
        if "euler" in s:
            angles = euler_to_ned_frd(v[s["euler"]], world, body)
        else:
            angles = quaternion_to_euler(quaternion)
        if self._previous_angles is not None:  # continuous roll and yaw across the +-pi cut
            angles[0] = unwrap_to(angles[0], self._previous_angles[0])
            angles[2] = unwrap_to(angles[2], self._previous_angles[2])
        self._previous_angles = angles
        self.eta[3:] = angles
        self.quaternion[:] = quaternion if quaternion is not None else euler_to_quaternion(*angles)
        linear, angular = v[s["linear_velocity"]], v[s["angular_velocity"]]
        if m.linear_velocity_frame == "body":
            self.nu[:3] = body_vector_to_frd(linear, body)
        else:
            self.nu[:3] = world_velocity_to_body(self.eta, world_vector_to_ned(linear, world))
        if m.angular_velocity_frame == "body":
            self.nu[3:] = body_vector_to_frd(angular, body)
        elif m.angular_velocity_frame == "world":
            self.nu[3:] = world_velocity_to_body(self.eta, world_vector_to_ned(angular, world))
        else:
            self.nu[3:] = euler_rates_to_body_rates(self.eta, euler_rates_to_ned_frd(angular, world, body))
        if self._own_commands is not None:  # what the plant got over the step just made
            if self._fresh_commands:
                self._commands[:] = v[s["commands"]]
            else:
                self._commands[:] = self._own_commands
            self._own_commands[:] = v[s["commands"]]
        if "thrust" in s:
            self.thrust_n[:] = 0.0
            self.thrust_n[np.asarray(self._slots) - 1] = v[s["thrust"]]
        else:
            self.thrust_n[:] = applied_thrust(self.vehicle, self._commands, self._slots)

    def _convert_checked(self) -> None:
        """`_convert_outputs`, with a pitch singularity said to be, perhaps, a unit's."""
        try:
            self._convert_outputs()
            check_pitch(self.eta[4])
        except SingularityError as exc:
            raise SingularityError(
                f"{exc}; the FMU declares no unit for {', '.join(self._unitless_angles)}, taken in rad: if they are "
                "in degrees, state it in the mapping: euler = { variables = [...], unit = \"deg\" }") from None

    def set_commands(self, commands: np.ndarray) -> None:
        if self._own_commands is not None:  # its own controller's commands drive it: ours go nowhere
            return
        self._commands[:] = commands
        self._inputs.values[:self._n_thrusters] = thruster_input_values(self.mapping.thrusters, self.vehicle, commands,
                                                                        self._thruster_units)

    def set_current(self, current_ned_m_s: np.ndarray) -> None:
        if self.mapping.current is None:
            if np.any(np.asarray(current_ned_m_s) != 0.0):
                raise ConfigError(f"mapping {self.mapping.origin} maps no current inputs "
                                  "([inputs.current]); this plant cannot take an ocean current")
            return
        current = world_vector_to_ned(current_ned_m_s, self.mapping.world_frame)
        if self._current_units is not None:
            current = self._current_units[0] * current + self._current_units[1]
        self._inputs.values[self._n_thrusters:] = current

    def step(self, time_s: float, step_s: float) -> None:
        self.slave.write(self._inputs)
        self.slave.do_step(time_s, step_s)
        self.slave.read(self._outputs)
        if self._unitless_angles:
            self._convert_checked()
        else:
            self._convert_outputs()
        if self._first_step_check:  # late outputs: the first step must show the written start values
            self._first_step_check = False
            problem = check_first_step(self.initial_state, self.eta, self.nu, Path(self.slave.path).name)
            if problem is not None:
                raise FmuError(problem)

    def accelerations(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The body origin's acceleration and the specific force, body FRD, m/s^2, from the
        mapped [outputs] acceleration / specific_force (either gives the other with gravity);
        None when the mapping maps neither (`FmuPlant.accelerations`)."""
        s, v, body = self._slices, self._outputs.values, self.mapping.body_frame
        if "acceleration" not in s and "specific_force" not in s:
            return None
        if self._output_units is not None:  # in the roles' units, m/s^2 (`_convert_outputs`)
            v = (v - self._output_units[1]) / self._output_units[0]
        accel = body_vector_to_frd(v[s["acceleration"]], body) if "acceleration" in s else None
        if "specific_force" in s:
            force = body_vector_to_frd(v[s["specific_force"]], body)
            return (accel if accel is not None else force + gravity_body(self.eta[3], self.eta[4])), force
        return None if accel is None else (accel, specific_force_body(self.eta, accel))

    def own_commands(self) -> np.ndarray | None:
        """A plant that holds its controller ([outputs] commands): the commands its controller gave
        it over the last step (result.csv's, `run_execution`); None for a plant we command."""
        return None if self._own_commands is None else self._commands.copy()

    # summary.json's clamped_steps: an output of our FMU that a mapping has no role for.
    clamped_steps: int | None = None

    @property
    def ssp_summary(self) -> dict | None:
        """summary.json's "ssp": the system, its components, scheme and order (`SspSystem.summary`);
        None when the plant is one FMU."""
        summary = getattr(self.slave, "summary", None)
        return summary() if summary is not None else None

    def close(self) -> None:
        self.slave.close()

    def __enter__(self) -> "MappedPlant":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
