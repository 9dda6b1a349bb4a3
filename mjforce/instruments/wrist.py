"""A wrist force/torque sensor, the tool it carries, and the tool's compensation.

``sensors.force_kind = "wrist"`` replaces the contact-force reading (MuJoCo's normal force at
the contact) by what a real force-controlled arm has: a six-axis sensor between the flange and
the tool. In MuJoCo the tool is a body welded to the tool link at its origin (its mass, centre
of mass and inertia; the tip sphere on it), and the sensor is MuJoCo's force and torque
sensors at a site there, whose frame is the tool link's. They read the wrench the flange
exerts on the tool, in that frame. With the tool's own weight W = m g (g = (0, 0, -9.81) m/s^2
in the world), the contact force F_c on the tip and the tool's acceleration a (of its centre
of mass), Newton's law for the tool gives the reading

    F_s = R^T (m (a - g) - F_c) + b(t)                     (R: the sensor frame in the world)

b(t) being the sensor's bias: ``sensors.force_bias_N`` on each force axis at the start, a
random walk of ``sensors.force_bias_drift_N_per_sqrt_s`` per axis (b grows as sigma sqrt(t)),
and a warm-up drift along the sensor's z axis, A (1 - exp(-t / tau))
(``sensors.force_thermal_drift_N``, ``sensors.force_thermal_time_s``); plus each axis's noise
(``sensors.force_noise_N``, a bound or a sigma as ``sensors.noise`` says). The sensor samples at
``sensors.force_sample_rate_hz`` (a whole fraction of the control rate), noise and all, and holds
the sample between.

**Compensation** (the force source): the tool's mass m^ and the bias b^ known, at rest (a = 0)

    F_c^ = -(F_s - b^) - m^ R^T g          (the contact force on the tip, sensor frame)
    f    = -e_z . F_c^                     (along the tool's axis, into the surface: N >= 0)

which is what the controller's force source gets, through the rest of the scalar force chain of
``mjforce.instruments.sensors`` (its low-pass, range, resolution and delay, at the control rate,
after the sample and hold; its bias and noise live on the axes here). What it leaves: the tool's
inertial force along the axis, m (R^T a)_z, a the centre of mass's acceleration (on a curved path
mostly the centripetal v^2 / r), the bias's drift since the tare, the parameters' errors, and
the tool axis's misalignment with the true normal (the built-in tasks hold the tool's z axis
along the inward normal, so f is the normal force).

Simplifications, said: the sensor carries the tool body alone (on the Panda, the hand stays on
the flange's side, as for a sensor mounted between the hand and the tool); the plugins' model
(Pinocchio) carries the true tool, whatever the compensation takes it for (a tool the model does
not know is ``model_error.payload_kg``); the centre of mass enters only the torque, which the
force source does not use (the identification reports it); the identification happens at
t = 0, no drift accruing while it runs.

**The tool's parameters** (``sensors.tool_compensation``):

- ``"identified"`` (the default), at rest, as practice has it: the arm holds still (motors at
  the model's gravity torque, contacts off) at the start posture and at the eight with its last
  three joints turned by +-0.3 rad; at each the sensor is averaged over ``IDENTIFY_SAMPLES``
  readings (its noise, ``sensors.force_noise_N`` per force axis and 0.01 m times it per torque
  axis, averaged down). The static wrench is
  linear in the unknowns: F_s = -m g_s + b_F, tau_s = g_s x (m c) + b_tau (g_s = R^T g, c the
  centre of mass in the sensor frame), so one least-squares solve gives m, c and the six biases.
- ``"given"``: m^ = m + ``sensors.tool_mass_error_kg`` (c^ = c), and the bias tared at the
  start posture, at rest, with those parameters.

The identification refuses (ValueError) postures that do not turn the sensor enough to tell the
mass from the biases (the stacked force matrix's condition number over ``MAX_CONDITION``: a robot
whose last joints all turn about the vertical), and a posture the motors cannot hold still.

The sensor frame's orientation R is the truth's (MuJoCo's site frame), not the encoders'
forward kinematics: an encoder's 1e-4 rad would move the weight's compensation by m g 1e-4 =
1 mN per kilogram, far below what is measured here.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace

import mujoco
import numpy as np

from mjforce.compiled.kernel import jit
from mjforce.world.elastic import set_rest

KINDS = ("contact", "wrist")
COMPENSATIONS = ("identified", "given")
#: readings averaged at each posture of the identification
IDENTIFY_SAMPLES = 100
#: the torque channels' noise as the force channels' times this arm (m; a six-axis sensor's
#: torque resolution is about 0.005-0.02 m times its force resolution)
TORQUE_NOISE_ARM_M = 0.01
NOISE_SCALE = np.array([1.0, 1.0, 1.0, TORQUE_NOISE_ARM_M, TORQUE_NOISE_ARM_M, TORQUE_NOISE_ARM_M])
#: the identification's largest condition number of its stacked force matrix (the Panda's and the
#: UR5's are 24-55 on the built-in tasks, force and torque)
MAX_CONDITION = 1e3
#: "held still": the largest joint acceleration at an identification posture, rad/s^2
AT_REST_RAD_S2 = 1e-6
#: a tool lighter than this has no centre of mass to report, kg
MIN_MASS_KG = 1e-6
#: the identification's turns of the last three joints from the start posture, rad
IDENTIFY_TURN_RAD = 0.3
#: the tool's inertia when none is given: a solid sphere of this radius about its centre, m
DEFAULT_TOOL_RADIUS_M = 0.03
#: the compiled part's layout: parameters, then state
N_PARAMS, N_STATE = 16, 8


@dataclass(frozen=True)
class ToolEstimate:
    """The tool's parameters and the sensor's bias as the compensation uses them."""

    mass_kg: float
    com_m: tuple[float, float, float]
    bias_force_N: tuple[float, float, float]
    bias_torque_Nm: tuple[float, float, float]


@dataclass(frozen=True)
class Wrist:
    """The wrist sensor and its tool (module docstring; SI).

    Attributes:
        tool_mass_kg: the tool's mass.
        tool_com_m: its centre of mass in the sensor's (the tool link's) frame.
        tool_inertia_kg_m2: its principal moments about the centre of mass (None: a solid
            sphere of radius DEFAULT_TOOL_RADIUS_M).
        bias_N: the bias on each force axis at the start.
        bias_drift_N_per_sqrt_s: each force axis's random walk.
        thermal_drift_N, thermal_time_s: the warm-up drift along z and its time constant.
        sample_rate_hz: the sensor's rate (0: every control step).
        compensation: "identified" or "given".
        mass_error_kg: the given mass's error.
        noise_N, gaussian: the force noise per axis (a bound or a sigma).
        estimate: the compensation's parameters (``identify``; None before).
        gravity: the world's gravity, m/s^2 (``identify`` takes MuJoCo's).
    """

    tool_mass_kg: float = 0.0
    tool_com_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tool_inertia_kg_m2: tuple[float, float, float] | None = None
    bias_N: float = 0.0
    bias_drift_N_per_sqrt_s: float = 0.0
    thermal_drift_N: float = 0.0
    thermal_time_s: float = 600.0
    sample_rate_hz: float = 0.0
    compensation: str = "identified"
    mass_error_kg: float = 0.0
    noise_N: float = 0.0
    gaussian: bool = False
    estimate: ToolEstimate | None = field(default=None, compare=False)
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)

    def inertia(self) -> tuple[float, float, float]:
        """The tool's principal moments, kg m^2."""
        if self.tool_inertia_kg_m2 is not None:
            return tuple(float(v) for v in self.tool_inertia_kg_m2)
        moment = 0.4 * self.tool_mass_kg * DEFAULT_TOOL_RADIUS_M**2
        return (moment, moment, moment)

    def hold_steps(self, dt: float) -> int:
        """Control periods between two samples (1: every one); ValueError unless the control
        rate is a whole multiple of the sample rate."""
        if self.sample_rate_hz <= 0:
            return 1
        ratio = 1.0 / (self.sample_rate_hz * dt)
        if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ValueError(f"must divide the control rate {1.0 / dt:g} Hz a whole number of times, "
                             f"got {self.sample_rate_hz:g} Hz")  # fmt: skip
        return round(ratio)

    def params(self, dt: float) -> np.ndarray:
        """The compiled part: [m^, b^_F (3), b_0 (3), sigma sqrt(dt), A, tau, dt, hold steps,
        g (3), noise], then the state [random walk (3), held f, held F_c^ in the world (3), started]."""
        est = self.estimate
        if est is None:
            raise ValueError("the wrist sensor's tool is not identified yet (Wrist.identify)")
        head = [est.mass_kg, *est.bias_force_N, self.bias_N, self.bias_N, self.bias_N,
                self.bias_drift_N_per_sqrt_s * math.sqrt(dt), self.thermal_drift_N, self.thermal_time_s, dt,
                float(self.hold_steps(dt)), *self.gravity, self.noise_N]  # fmt: skip
        return np.concatenate([head, np.zeros(N_STATE)])

    def describe(self) -> dict[str, object]:
        """For metrics.json: the tool, and what the compensation took it for."""
        est = self.estimate
        out: dict[str, object] = {"tool_mass_kg": self.tool_mass_kg, "tool_com_m": list(self.tool_com_m),
                                  "compensation": self.compensation}  # fmt: skip
        if est is not None:
            out.update(
                estimated_mass_kg=est.mass_kg,
                estimated_com_m=list(est.com_m),
                mass_error_kg=est.mass_kg - self.tool_mass_kg,
                com_error_m=float(np.linalg.norm(np.subtract(est.com_m, self.tool_com_m))),
                bias_error_N=float(np.linalg.norm(np.subtract(est.bias_force_N, [self.bias_N] * 3))),
            )
        return out

    def identify(self, mj: mujoco.MjModel, ft_sensor: int, ft_site: int, q0: np.ndarray, seed: int) -> Wrist:
        """This sensor with its ``estimate`` (module docstring: identified at rest, or given and tared)."""
        rng = np.random.default_rng([seed, 34])
        postures = [np.asarray(q0, dtype=float)]
        if self.compensation == "identified":
            last = range(max(0, len(q0) - 3), len(q0))
            for signs in itertools.product((-1.0, 1.0), repeat=len(last)):
                q = postures[0].copy()
                for j, s in zip(last, signs, strict=True):
                    q[j] += s * IDENTIFY_TURN_RAD
                postures.append(q)
        readings = [self._at_rest(mj, ft_sensor, ft_site, q, rng) for q in postures]
        if self.compensation == "given":
            m = self.tool_mass_kg + self.mass_error_kg
            c = np.asarray(self.tool_com_m, dtype=float)
            F, tau, g_s = readings[0]
            b_F, b_tau = F + m * g_s, tau - np.cross(g_s, m * c)
            return replace(self, estimate=_estimate(m, c, b_F, b_tau), gravity=_floats(mj.opt.gravity))
        A_F, y_F, A_t, y_t = [], [], [], []
        for F, tau, g_s in readings:
            A_F.append(np.column_stack([-g_s, np.eye(3)]))
            y_F.append(F)
            skew = np.array([[0.0, -g_s[2], g_s[1]], [g_s[2], 0.0, -g_s[0]], [-g_s[1], g_s[0], 0.0]])
            A_t.append(np.column_stack([skew, np.eye(3)]))
            y_t.append(tau)
        A_F, A_t = np.vstack(A_F), np.vstack(A_t)
        for what, A in (("force", A_F), ("torque", A_t)):
            if np.linalg.cond(A) > MAX_CONDITION:
                raise ValueError(f"the identification's postures do not turn the sensor enough to tell the tool from "
                                 f"the bias ({what} matrix's condition number {np.linalg.cond(A):.3g}); give the "
                                 "tool's parameters (tool_compensation = 'given')")  # fmt: skip
        xF = np.linalg.lstsq(A_F, np.concatenate(y_F), rcond=None)[0]
        xt = np.linalg.lstsq(A_t, np.concatenate(y_t), rcond=None)[0]
        m = float(xF[0])
        c = xt[:3] / m if m > MIN_MASS_KG else np.zeros(3)
        return replace(self, estimate=_estimate(m, c, xF[1:], xt[3:]), gravity=_floats(mj.opt.gravity))

    def _at_rest(
        self, mj: mujoco.MjModel, ft_sensor: int, ft_site: int, q: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(F_s, tau_s, g_s): the sensor held still at q (the motors at MuJoCo's own gravity
        torque, contacts off), with its bias at the start and averaged noise."""
        d = mujoco.MjData(mj)
        saved = mj.opt.disableflags
        mj.opt.disableflags = saved | int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        try:
            set_rest(mj, d, q)  # an elastic joint's spring holding its link (mjforce.world.elastic)
            mujoco.mj_forward(mj, d)
            d.ctrl[:] = d.qfrc_bias[: len(q)]  # at rest, qfrc_bias is gravity: the arm held still
            mujoco.mj_forward(mj, d)
        finally:
            mj.opt.disableflags = saved
        if np.max(np.abs(d.qacc)) > AT_REST_RAD_S2:
            raise ValueError(f"the motors cannot hold the arm still at an identification posture (|qacc| "
                             f"{np.max(np.abs(d.qacc)):.3g} rad/s^2); give the tool's parameters")  # fmt: skip
        reading = d.sensordata[ft_sensor : ft_sensor + 6].copy()
        reading[:3] += self.bias_N
        if self.noise_N > 0:
            draws = (rng.standard_normal((IDENTIFY_SAMPLES, 6)) if self.gaussian
                     else rng.uniform(-1.0, 1.0, (IDENTIFY_SAMPLES, 6)))  # fmt: skip
            reading += self.noise_N * draws.mean(axis=0) * NOISE_SCALE
        R = d.site_xmat[ft_site].reshape(3, 3)
        return reading[:3], reading[3:], R.T @ mj.opt.gravity


def _floats(v: np.ndarray) -> tuple[float, float, float]:
    a, b, c = (float(x) for x in v)
    return a, b, c


def _estimate(m: float, c: np.ndarray, b_F: np.ndarray, b_tau: np.ndarray) -> ToolEstimate:
    return ToolEstimate(float(m), _floats(c), _floats(b_F), _floats(b_tau))


@jit
def compensated(w: np.ndarray, ft: np.ndarray, xmat: np.ndarray, walk: np.ndarray, k: int) -> float:
    """The compensated force along the tool's axis at control step k (module docstring), N;
    the world vector F_c^ into w's state. w is the part ``Wrist.params`` made; ft MuJoCo's six
    readings, xmat the sensor frame's rotation (row-major), walk six draws: three standard
    normals for the bias's walk, then the three axes' noise (uniform in [-1, 1] or standard normal)."""
    st = w[N_PARAMS:]
    bias = np.empty(3)
    thermal = w[8] * (1.0 - math.exp(-k * w[10] / w[9])) if w[8] != 0.0 else 0.0
    for a in range(3):  # the bias at this step; then its random walk goes on, sample or not
        bias[a] = w[4 + a] + st[a] + (thermal if a == 2 else 0.0)
        st[a] += w[7] * walk[a]
    hold = int(w[11])
    if hold > 1 and k % hold != 0 and st[7] != 0.0:  # between two samples: the last one held
        return st[3]
    fc = np.empty(3)
    for a in range(3):  # F_c^ = -(F_s - b^) - m^ R^T g, with R = xmat's rows
        g_s = xmat[a] * w[12] + xmat[3 + a] * w[13] + xmat[6 + a] * w[14]
        fc[a] = -(ft[a] + bias[a] + w[15] * walk[3 + a] - w[1 + a]) - w[0] * g_s
    for a in range(3):  # the world vector, R F_c^
        st[4 + a] = xmat[3 * a] * fc[0] + xmat[3 * a + 1] * fc[1] + xmat[3 * a + 2] * fc[2]
    st[3] = -fc[2]
    st[7] = 1.0
    return st[3]
