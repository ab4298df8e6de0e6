"""Reference trajectories eta_ref(t) with analytic first and second time derivatives.

A trajectory gives, at a time t (seconds), the 6-vectors eta_r = [x, y, z, phi, theta, psi]
(NED, 3-2-1 Euler angles), eta_dot_r and eta_ddot_r. The SQS design (Kumar, Dasgupta & Kumar
2008) needs all three: xi_r = [eta_r; eta_dot_r] is the nominal trajectory it linearizes about,
and eta_ddot_r enters the nominal input (Eq. 20) and the incremental feedforward (Eq. 24).

Two trajectories:

- `Helix`: the paper's test trajectory (Sec. 6),
  eta_r(t) = [r cos(a t), r sin(a t), b t, 0, 0, pi/2 + a t] (plus an optional centre offset).
  psi_r grows without bound; the controller wraps angle errors.
- `Lawnmower`: a survey pattern of parallel straight legs joined by 180 degree turns. Every
  turn is flown at constant speed V with the heading following a septic "smoothstep"
  psi = psi_leg +- pi h(tau), h(tau) = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7, whose first
  three derivatives vanish at both ends: the curvature kappa = psi_dot / V rises smoothly
  from zero and falls back to zero, so eta_r is C3 (thus C2) everywhere, including at the
  junctions of legs and turns. Velocity and acceleration are closed forms
  (p_dot = V [cos psi, sin psi], p_ddot = V psi_dot [-sin psi, cos psi]); the position inside a
  turn is the integral of the velocity, evaluated by Gauss-Legendre quadrature of an entire
  (analytic) integrand, accurate to rounding. The turn duration is chosen so that each turn
  moves the vehicle exactly one leg spacing across track; by symmetry a turn ends at the
  along-track station where it began. Before t = 0 and after the last leg the reference
  continues straight along the first / last leg, so there is no stop (which would break C1).

Each kind is defined in its own frame (the helix about its axis through the NED origin, the
lawnmower from the NED origin heading north) and placed in NED by a rigid motion, the same for
every kind (`_Placed`): a rotation by Delta about the down axis, then a translation, chosen so
that the reference starts (t = 0) at `origin_ned_m` with the heading `heading_rad`:

    p(t) = origin + R_z(Delta) (p_shape(t) - p_shape(0)),   psi(t) = psi_shape(t) + Delta,
    Delta = heading_rad - psi_shape(0),

R_z the yaw factor of Fossen's R_b^n (Eq. 2.18). The derivatives follow: p_dot = R_z p_dot_shape,
p_ddot = R_z p_ddot_shape, the angle rates unchanged; roll and pitch are not touched. So the
body-frame velocities J^-1(eta) eta_dot of the placed reference are the shape's. `anchor =
"vehicle"` leaves origin and heading to the run: the reference is placed at the vehicle's
position and heading when the run starts (`anchored_spec`).

`check_pitch_range` rejects a trajectory whose pitch reaches |theta| >= 90 deg (the Euler
singularity of J(eta)) with ConfigError.
"""

from __future__ import annotations

import inspect
import math
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .errors import ConfigError


@runtime_checkable
class Trajectory(Protocol):
    """What the controller needs of a reference trajectory (times in seconds)."""

    def evaluate(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(eta_r, eta_dot_r, eta_ddot_r) at time t_s, three new 6-vectors."""
        ...

    def eta(self, t_s: float) -> np.ndarray: ...

    def eta_dot(self, t_s: float) -> np.ndarray: ...

    def eta_ddot(self, t_s: float) -> np.ndarray: ...

    def spec(self) -> dict[str, Any]:
        """A plain dict (JSON-able) from which `trajectory_from_spec` rebuilds this trajectory."""
        ...


class _Derivatives:
    """eta / eta_dot / eta_ddot from `evaluate`."""

    def evaluate(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError

    def eta(self, t_s: float) -> np.ndarray:
        return self.evaluate(t_s)[0]

    def eta_dot(self, t_s: float) -> np.ndarray:
        return self.evaluate(t_s)[1]

    def eta_ddot(self, t_s: float) -> np.ndarray:
        return self.evaluate(t_s)[2]

    def reference(self, t_s: float):
        """eta_r, eta_dot_r, eta_ddot_r at t_s end to end (18 values): what the controller's
        C step reads each period, in one assignment to its buffer."""
        return np.concatenate(self.evaluate(t_s))


def _finite(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"trajectory: '{name}' must be a finite number, got {value!r}")
    return float(value)


def _positive(value: Any, name: str) -> float:
    value = _finite(value, name)
    if value <= 0.0:
        raise ConfigError(f"trajectory: '{name}' must be positive, got {value!r}")
    return value


ANCHOR_VEHICLE = "vehicle"
PLACEMENT_KEYS = ("origin_ned_m", "heading_rad", "anchor")  # every kind's (`_Placed`)


def _vector(value: Any, n: int, name: str) -> tuple[float, ...]:
    try:
        items = tuple(value)
    except TypeError:
        raise ConfigError(f"trajectory: '{name}' must be a list of {n} numbers") from None
    if len(items) != n:
        raise ConfigError(f"trajectory: '{name}' must be a list of {n} numbers")
    return tuple(_finite(v, f"{name}[{i}]") for i, v in enumerate(items))


class _Placed(_Derivatives):
    """A kind's shape (`_shape(t)`, in its own frame) placed rigidly in NED (see the module
    docstring). origin_ned_m = [N, E, D] m: the position at t = 0 (None: the shape's own);
    heading_rad: psi at t = 0 (None: the shape's own); anchor = "vehicle": both from the
    vehicle at the run's start (until then, the shape's own)."""

    def _place(self, origin_ned_m, heading_rad, anchor) -> None:
        if anchor is not None and anchor != ANCHOR_VEHICLE:
            raise ConfigError(f"trajectory: 'anchor' must be \"{ANCHOR_VEHICLE}\" (start where the vehicle is when "
                              f"the run starts), got {anchor!r}")
        if anchor is not None and (origin_ned_m is not None or heading_rad is not None):
            given = " and ".join(k for k, v in (("origin_ned_m", origin_ned_m), ("heading_rad", heading_rad))
                                 if v is not None)
            raise ConfigError(f"trajectory: anchor = \"{ANCHOR_VEHICLE}\" takes the start position and heading "
                              f"from the vehicle; remove {given}, or remove anchor")
        self.anchor = anchor
        self.origin_ned_m = None if origin_ned_m is None else _vector(origin_ned_m, 3, "origin_ned_m")
        self.heading_rad = None if heading_rad is None else _finite(heading_rad, "heading_rad")
        self._identity = self.origin_ned_m is None and self.heading_rad is None
        eta0 = self._shape(0.0)[0]
        delta = 0.0 if self.heading_rad is None else self.heading_rad - float(eta0[5])
        self._cos, self._sin, self._delta = math.cos(delta), math.sin(delta), delta
        x0, y0 = self._cos * eta0[0] - self._sin * eta0[1], self._sin * eta0[0] + self._cos * eta0[1]
        start = eta0[:3] if self.origin_ned_m is None else self.origin_ned_m
        self._shift = (start[0] - x0, start[1] - y0, start[2] - float(eta0[2]))

    def _shape(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError

    def placement(self) -> tuple[bool, float, float, float, tuple[float, float, float]]:
        """(identity, cos Delta, sin Delta, Delta, shift): the rigid motion `evaluate` applies,
        as computed once here (the controller FMU's reference in C applies these numbers)."""
        return self._identity, self._cos, self._sin, self._delta, tuple(float(v) for v in self._shift)

    def evaluate(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        eta, eta_dot, eta_ddot = self._shape(t_s)
        if self._identity:
            return eta, eta_dot, eta_ddot
        return self._placed_pose(eta), self._rotated(eta_dot), self._rotated(eta_ddot)

    def _placed_pose(self, eta: np.ndarray) -> np.ndarray:
        """origin + R_z(Delta) (p - p_shape(0)), psi + Delta (phi, theta as they are)."""
        if self._identity:
            return eta
        c, s, (dx, dy, dz) = self._cos, self._sin, self._shift
        x, y = float(eta[0]), float(eta[1])
        return np.array([dx + c * x - s * y, dy + s * x + c * y, dz + eta[2], eta[3], eta[4], eta[5] + self._delta])

    def _rotated(self, v: np.ndarray) -> np.ndarray:
        """A derivative of the pose in NED: its horizontal part rotated by R_z(Delta)."""
        c, s = self._cos, self._sin
        x, y = float(v[0]), float(v[1])
        return np.array([c * x - s * y, s * x + c * y, v[2], v[3], v[4], v[5]])

    def _placement_spec(self) -> dict[str, Any]:
        spec: dict[str, Any] = {}
        if self.origin_ned_m is not None:
            spec["origin_ned_m"] = list(self.origin_ned_m)
        if self.heading_rad is not None:
            spec["heading_rad"] = self.heading_rad
        if self.anchor is not None:
            spec["anchor"] = self.anchor
        return spec


class Helix(_Placed):
    """The paper's helix (Sec. 6): eta_r = [r cos(a t), r sin(a t), b t, 0, 0, psi0 + a t], placed.

    radius_m r > 0, omega_rad_s a != 0 (angular rate about the NED z axis), climb_m_s b
    (dz/dt; NED z points down, so b > 0 descends). psi0 = pi/2 for a > 0 (the paper's
    choice: the heading is tangent to the circle, pure surge) and -pi/2 for a < 0. Unplaced it
    starts at [r, 0, 0] with heading psi0; origin_ned_m, heading_rad, anchor: `_Placed`.
    """

    def __init__(
        self,
        radius_m: float,
        omega_rad_s: float,
        climb_m_s: float,
        origin_ned_m: tuple[float, float, float] | None = None,
        heading_rad: float | None = None,
        anchor: str | None = None,
    ) -> None:
        self.radius_m = _positive(radius_m, "radius_m")
        self.omega_rad_s = _finite(omega_rad_s, "omega_rad_s")
        if self.omega_rad_s == 0.0:
            raise ConfigError("trajectory: 'omega_rad_s' must be non-zero (a = 0 is no helix)")
        self.climb_m_s = _finite(climb_m_s, "climb_m_s")
        self.psi0_rad = math.copysign(math.pi / 2.0, self.omega_rad_s)
        self._place(origin_ned_m, heading_rad, anchor)

    def _values(self, t_s: float) -> list[float]:
        """The unplaced eta_r, eta_dot_r, eta_ddot_r at t_s as 18 Python floats: the helix's one
        formula, which `_shape` and `reference` share (so both give the same bits)."""
        r, a, b = self.radius_m, self.omega_rad_s, self.climb_m_s
        c, s = math.cos(a * t_s), math.sin(a * t_s)
        return [*self._pose(t_s, c, s), -r * a * s, r * a * c, b, 0.0, 0.0, a,
                -r * a * a * c, -r * a * a * s, 0.0, 0.0, 0.0, 0.0]

    def _shape(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        v = self._values(t_s)
        return np.array(v[0:6]), np.array(v[6:12]), np.array(v[12:18])

    def reference(self, t_s: float):
        # Unplaced, the 18 floats go to the controller's buffer as they are: no three arrays
        # made and copied each period (about 2 us of a 45 us in-process step).
        return self._values(t_s) if self._identity else super().reference(t_s)

    def eta(self, t_s: float) -> np.ndarray:
        """eta_r alone (what the recorder needs each step), without the derivatives."""
        a = self.omega_rad_s
        return self._placed_pose(np.array(self._pose(t_s, math.cos(a * t_s), math.sin(a * t_s))))

    def _pose(self, t_s: float, c: float, s: float) -> list[float]:
        """The unplaced eta_r at t_s, given c, s = cos, sin(omega t_s)."""
        r, a, b = self.radius_m, self.omega_rad_s, self.climb_m_s
        return [r * c, r * s, b * t_s, 0.0, 0.0, self.psi0_rad + a * t_s]

    def spec(self) -> dict[str, Any]:
        return {
            "kind": "helix",
            "radius_m": self.radius_m,
            "omega_rad_s": self.omega_rad_s,
            "climb_m_s": self.climb_m_s,
        } | self._placement_spec()


# Septic smoothstep: h(0) = 0, h(1) = 1, h', h'', h''' = 0 at both ends; h(1 - s) = 1 - h(s).
def _smoothstep(tau: float) -> tuple[float, float, float]:
    """h, dh/dtau, d2h/dtau2."""
    u = 1.0 - tau
    h = tau**4 * (35.0 - 84.0 * tau + 70.0 * tau**2 - 20.0 * tau**3)
    dh = 140.0 * tau**3 * u**3
    ddh = 420.0 * tau**2 * u**2 * (1.0 - 2.0 * tau)
    return h, dh, ddh


def _smoothstep_array(tau: np.ndarray) -> np.ndarray:
    return tau**4 * (35.0 - 84.0 * tau + 70.0 * tau**2 - 20.0 * tau**3)


# Gauss-Legendre nodes on [0, 1]; the turn integrands cos/sin(pi h(s)) are entire functions,
# so this order integrates them to rounding over any sub-interval [0, tau].
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(40)
_GL_NODES = 0.5 * (_GL_NODES + 1.0)
_GL_WEIGHTS = 0.5 * _GL_WEIGHTS


def turn_quadrature() -> tuple[np.ndarray, np.ndarray]:
    """The Gauss-Legendre nodes and weights on [0, 1] of the lawnmower's turns (copies)."""
    return _GL_NODES.copy(), _GL_WEIGHTS.copy()


def _turn_integrals(tau: float) -> tuple[float, float]:
    """(int_0^tau cos(pi h(s)) ds, int_0^tau sin(pi h(s)) ds)."""
    if tau <= 0.0:
        return 0.0, 0.0
    angle = math.pi * _smoothstep_array(tau * _GL_NODES)
    w = tau * _GL_WEIGHTS
    return float(w @ np.cos(angle)), float(w @ np.sin(angle))


class Lawnmower(_Placed):
    """A lawnmower survey at constant depth and speed (see the module docstring), placed.

    leg_length_m: length of each straight leg; leg_spacing_m: distance between legs;
    n_legs >= 1; speed_m_s: constant speed along the path; turn_side = +1 stacks the legs to
    starboard (first turn with positive yaw rate), -1 to port. Unplaced, the first leg starts
    at the NED origin heading north; origin_ned_m (the first leg's start, its depth the survey's),
    heading_rad (the first leg's direction), anchor: `_Placed`.
    """

    def __init__(
        self,
        leg_length_m: float,
        leg_spacing_m: float,
        n_legs: int,
        speed_m_s: float,
        turn_side: int = 1,
        origin_ned_m: tuple[float, float, float] | None = None,
        heading_rad: float | None = None,
        anchor: str | None = None,
    ) -> None:
        self.leg_length_m = _positive(leg_length_m, "leg_length_m")
        self.leg_spacing_m = _positive(leg_spacing_m, "leg_spacing_m")
        if isinstance(n_legs, bool) or not isinstance(n_legs, int) or n_legs < 1:
            raise ConfigError(f"trajectory: 'n_legs' must be an integer >= 1, got {n_legs!r}")
        self.n_legs = n_legs
        self.speed_m_s = _positive(speed_m_s, "speed_m_s")
        if turn_side not in (1, -1) or isinstance(turn_side, bool):
            raise ConfigError(f"trajectory: 'turn_side' must be +1 or -1, got {turn_side!r}")
        self.turn_side = int(turn_side)

        V = self.speed_m_s
        _, self._sin_integral = _turn_integrals(1.0)
        self.leg_duration_s = self.leg_length_m / V
        # Cross-track displacement of a turn = V T int_0^1 sin(pi h) = leg spacing.
        self.turn_duration_s = self.leg_spacing_m / (V * self._sin_integral)
        self.period_s = self.leg_duration_s + self.turn_duration_s
        self.duration_s = self.n_legs * self.leg_duration_s + (self.n_legs - 1) * self.turn_duration_s
        # Start point and heading of every leg, in the shape's frame (first leg north from the origin).
        along = np.array([1.0, 0.0])
        across = self.turn_side * np.array([0.0, 1.0])  # starboard of the first leg for +1
        self._leg_start = []
        self._leg_heading = []
        self._turn_sign = []
        for k in range(self.n_legs):
            sign_k = 1.0 if k % 2 == 0 else -1.0
            base = k * self.leg_spacing_m * across
            if k % 2 == 1:
                base = base + self.leg_length_m * along
            self._leg_start.append(base)
            self._leg_heading.append(0.0 if k % 2 == 0 else self.turn_side * math.pi)
            # Turn after leg k: heading rises by pi from an even leg, falls back from an odd one
            # (times turn_side), so legs stack on one side and psi stays in one band of width pi.
            self._turn_sign.append(self.turn_side * sign_k)
        self._place(origin_ned_m, heading_rad, anchor)

    def legs(self) -> list[tuple[float, float, float, float]]:
        """Per leg, in the shape's frame: its start (x, y), its heading and the sign of the turn
        after it, as computed once here (the controller FMU's reference in C reads them)."""
        return [(float(start[0]), float(start[1]), float(heading), float(sign))
                for start, heading, sign in zip(self._leg_start, self._leg_heading, self._turn_sign)]

    def _straight(self, k: int, dt_s: float):
        psi = self._leg_heading[k]
        c, s = math.cos(psi), math.sin(psi)
        V = self.speed_m_s
        x0, y0 = self._leg_start[k]
        eta = np.array([x0 + V * dt_s * c, y0 + V * dt_s * s, 0.0, 0.0, 0.0, psi])
        eta_dot = np.array([V * c, V * s, 0.0, 0.0, 0.0, 0.0])
        return eta, eta_dot, np.zeros(6)

    def _turn(self, k: int, dt_s: float):
        T = self.turn_duration_s
        V = self.speed_m_s
        tau = dt_s / T
        h, dh, ddh = _smoothstep(tau)
        sign = self._turn_sign[k]
        psi_leg = self._leg_heading[k]
        psi = psi_leg + sign * math.pi * h
        psi_dot = sign * math.pi * dh / T
        psi_ddot = sign * math.pi * ddh / T**2
        # Position: leg end + V T int_0^tau [cos, sin](psi_leg + sign pi h(s)) ds.
        ic, is_ = _turn_integrals(tau)
        cl, sl = math.cos(psi_leg), math.sin(psi_leg)
        # [cos, sin](psi_leg + sign*alpha) = R(psi_leg) [cos alpha, sign sin alpha]
        dx = V * T * (cl * ic - sl * sign * is_)
        dy = V * T * (sl * ic + cl * sign * is_)
        x_end = self._leg_start[k][0] + self.leg_length_m * cl
        y_end = self._leg_start[k][1] + self.leg_length_m * sl
        c, s = math.cos(psi), math.sin(psi)
        eta = np.array([x_end + dx, y_end + dy, 0.0, 0.0, 0.0, psi])
        eta_dot = np.array([V * c, V * s, 0.0, 0.0, 0.0, psi_dot])
        eta_ddot = np.array([-V * psi_dot * s, V * psi_dot * c, 0.0, 0.0, 0.0, psi_ddot])
        return eta, eta_dot, eta_ddot

    def _shape(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if t_s <= 0.0:
            return self._straight(0, t_s)
        k = int(t_s // self.period_s)
        if k >= self.n_legs:
            k = self.n_legs - 1
        local = t_s - k * self.period_s
        if local <= self.leg_duration_s or k == self.n_legs - 1:
            return self._straight(k, local)
        return self._turn(k, local - self.leg_duration_s)

    def spec(self) -> dict[str, Any]:
        return {
            "kind": "lawnmower",
            "leg_length_m": self.leg_length_m,
            "leg_spacing_m": self.leg_spacing_m,
            "n_legs": self.n_legs,
            "speed_m_s": self.speed_m_s,
            "turn_side": self.turn_side,
        } | self._placement_spec()


_KINDS = {"helix": Helix, "lawnmower": Lawnmower}


def trajectory_from_spec(spec: dict[str, Any]) -> Trajectory:
    """Rebuild a trajectory from its `spec()` dict (e.g. a TOML table or a saved design)."""
    if not isinstance(spec, dict) or "kind" not in spec:
        raise ConfigError("trajectory: a spec must be a table with a 'kind' key")
    kind = spec["kind"]
    if kind not in _KINDS:
        raise ConfigError(f"trajectory: unknown kind '{kind}'; expected one of {', '.join(_KINDS)}")
    args = {key: value for key, value in spec.items() if key != "kind"}
    cls = _KINDS[kind]
    keys = _keys_of(cls)
    unknown = [key for key in args if key not in keys]
    missing = [key for key, required in keys.items() if required and key not in args]
    if unknown or missing:
        what = (f"unknown key '{unknown[0]}'" if unknown else
                f"missing key{'s' if len(missing) > 1 else ''} {', '.join(repr(k) for k in missing)}")
        listed = ", ".join(f"{key}{'' if required else ' (optional)'}" for key, required in keys.items())
        raise ConfigError(f"trajectory '{kind}': {what}; its keys are {listed} (docs/experiments.md#trajectories)")
    return cls(**args)


def anchored_spec(spec: dict[str, Any], eta: np.ndarray) -> dict[str, Any]:
    """The spec of `anchor = "vehicle"` resolved at the vehicle's pose eta (m, rad): the start
    at its position, the heading its yaw (roll and pitch are not the reference's to take)."""
    placed = {key: value for key, value in spec.items() if key != "anchor"}
    placed["origin_ned_m"] = [float(v) for v in eta[:3]]
    placed["heading_rad"] = float(eta[5])
    return placed


def _keys_of(cls) -> dict[str, bool]:
    """A trajectory kind's keys, read from its constructor: name -> required (no default)."""
    parameters = list(inspect.signature(cls.__init__).parameters.values())[1:]
    return {p.name: p.default is inspect.Parameter.empty for p in parameters}


def check_pitch_range(
    trajectory: Trajectory, t0_s: float, t1_s: float, step_s: float = 0.1
) -> None:
    """Raise ConfigError if |theta_r| reaches 90 deg anywhere on a grid over [t0_s, t1_s]."""
    if not step_s > 0.0:
        raise ConfigError(f"trajectory check: 'step_s' must be positive, got {step_s!r}")
    n = max(1, int(math.ceil((t1_s - t0_s) / step_s)))
    for t in np.linspace(t0_s, t1_s, n + 1):
        theta = float(trajectory.evaluate(float(t))[0][4])
        if not abs(theta) < math.pi / 2.0:
            raise ConfigError(
                f"trajectory reaches pitch theta = {math.degrees(theta):.2f} deg at t = {t:.3f} s; "
                "3-2-1 Euler angles are singular at |theta| = 90 deg, keep |theta| below it"
            )
