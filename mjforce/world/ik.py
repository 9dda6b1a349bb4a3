"""General inverse kinematics along a path, for any n-joint robot (Pinocchio).

The joint references of a task are computed ahead, once per run: the path is
sampled evenly in arc length, and at each sample the tip pose is solved for by
damped least squares (Levenberg-Marquardt steps on Pinocchio's frame Jacobian),
starting from the previous sample's solution, so the joint path is continuous
and stays on one branch (the first guess, ``task.q_guess``, picks it). A cubic
spline q(s) through the samples then gives the references at any instant by
the chain rule with the time law s(t): qd = q(s), qd_dot = q'(s) s',
qd_ddot = q''(s) s'^2 + q'(s) s'' (so they start and end at rest with the
law). The tip's orientation is held where the robot has the freedom
(``orientation="normal"``): its z axis along the surface's inward normal, its
x axis along the path; otherwise (``"free"``) only the tip's position is
solved for. Joints the pose leaves to spare (the Panda's seventh; three of the UR5's
with a free orientation) follow a posture, the first guess: each sample's solution is
the one nearest it (``solve_pose``), so the spare joints neither drift along the path
nor depend on where the path starts.

The planar arm's closed form (``mjforce.world.task.TwoLinkIK``) stays for the
paper's arm; tests/test_ik.py holds the two to each other.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from mjforce.world.dynamics import Dynamics
from mjforce.world.surface import Curve, Surface

#: the largest pose error accepted at each sample (m, and rad for the orientation)
TOLERANCE = 1e-10
_DAMPING = 1e-6  # Levenberg-Marquardt's mu^2, small: the poses asked for are well inside the workspace
_MAX_STEP_RAD = 0.2  # per iteration, so a far first guess cannot jump branches
_ITERATIONS = 200
_POSTURE_TOLERANCE_RAD = 1e-9  # the posture's null-space step left at convergence


def frame_along(normal: np.ndarray, tangent: np.ndarray) -> np.ndarray:
    """The tool's target rotation: columns x (the tangent, made normal to z), y = z x x,
    z = -normal (into the surface)."""
    z = -normal / np.linalg.norm(normal)
    x = tangent - (tangent @ z) * z
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def solve_pose(
    dyn: Dynamics,
    x: np.ndarray,
    R: np.ndarray | None,
    q0: np.ndarray,
    dim: int = 3,
    posture: np.ndarray | None = None,
) -> tuple[np.ndarray, float]:
    """(q, residual): joint positions putting the tip at x (its first dim coordinates) and, if
    R is given, the tip frame at rotation R; damped least squares from q0. With a posture q_p
    (rad) and joints to spare (n > the pose's m coordinates), each step also moves the spare
    joints toward it, dq += (I - J^+ J)(q_p - q), J^+ = J^T (J J^T)^-1: at convergence q is the
    pose's solution nearest q_p (the null-space posture task; docs/robots.md)."""
    q = np.array(q0, dtype=float)
    err = np.inf
    for _ in range(_ITERATIONS):
        p, Rq = dyn.tip_pose(q)
        e = x[:dim] - p[:dim]
        J = dyn.tip_jacobian6(q)
        if R is not None:
            e = np.concatenate([e, pin.log3(R @ Rq.T)])  # the rotation still to go, world axes
            J = np.vstack([J[:dim], J[3:]])
        else:
            J = J[:dim]
        err = float(np.max(np.abs(e)))
        spare = posture is not None and J.shape[1] > J.shape[0]
        if spare:  # the posture's step within the pose's null space
            toward = posture - q
            drift = toward - J.T @ np.linalg.solve(J @ J.T, J @ toward)
        if err < TOLERANCE and (not spare or float(np.max(np.abs(drift))) < _POSTURE_TOLERANCE_RAD):
            break
        dq = J.T @ np.linalg.solve(J @ J.T + _DAMPING * np.eye(len(e)), e)
        if spare:
            dq += drift
        big = float(np.max(np.abs(dq)))
        q += dq * (min(1.0, _MAX_STEP_RAD / big) if big > 0 else 1.0)
    return q, err


class PathIK:
    """Joint references along a path on a surface, computed ahead (the module's docstring).

    Args:
        dyn: the robot's model.
        surface: the surface (its normal sets the orientation).
        curve: the path, by arc length.
        q_guess: the first sample's first guess, rad.
        orientation: "normal" or "free".
        dim: the task coordinates solved for (3; 2 for a planar arm, position only).
        samples: points along the path.
        heading: the tool's x axis for the orientation, if not the path's tangent (a path along
            the normal: an approach or a retract), a task-space vector.
        posture: rad, the joints' posture that a robot with joints to spare (the Panda's seventh
            for a pose) keeps nearest at each sample (``solve_pose``); None: the spare joints
            move least from the sample before.

    Raises:
        ValueError: a sample has no solution within TOLERANCE (out of reach, or a singular pose).
    """

    def __init__(
        self,
        dyn: Dynamics,
        surface: Surface,
        curve: Curve,
        q_guess: np.ndarray,
        orientation: str = "normal",
        dim: int = 3,
        samples: int = 401,
        heading: np.ndarray | None = None,
        posture: np.ndarray | None = None,
    ) -> None:
        if orientation not in ("normal", "free"):
            raise ValueError(f"orientation must be 'normal' or 'free', got {orientation!r}")
        if len(q_guess) != dyn.n:
            raise ValueError(f"the first guess has {len(q_guess)} joint positions for {dyn.n} joints")
        self.dyn, self.curve, self.length = dyn, curve, curve.length
        s = np.linspace(0.0, self.length, samples)
        x, xd, _ = curve.kinematics(s, np.ones_like(s), np.zeros_like(s))  # xd: the unit tangent
        q = np.asarray(q_guess, dtype=float)
        qs = []
        self.residual = 0.0
        for k in range(samples):
            along = xd[k] if heading is None else heading
            R = frame_along(surface.normal(x[k]), along) if orientation == "normal" else None
            q, err = solve_pose(dyn, x[k], R, q, dim, posture)
            if not err < TOLERANCE:
                where = "its start" if k == 0 else f"{s[k]:.3g} m along it"
                raise ValueError(f"no joint positions put the tip on the path at {where} (pose error {err:.2g})")
            self.residual = max(self.residual, err)
            qs.append(q.copy())
        self.q_samples = np.array(qs)
        from scipy.interpolate import CubicSpline  # here: a planar run never pays its import

        self.spline = CubicSpline(s, self.q_samples, axis=0) if self.length > 0 else None

    def along(self, s: np.ndarray, sd: np.ndarray, sdd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """qd, qd_dot, qd_ddot (..., n) at arc lengths s (m) moving at sd (m/s), sdd (m/s^2)."""
        s = np.asarray(s, dtype=float)
        if self.spline is None:  # a zero-length path: hold the one pose
            q = np.broadcast_to(self.q_samples[0], (*s.shape, self.dyn.n)).copy()
            return q, np.zeros_like(q), np.zeros_like(q)
        s = np.clip(s, 0.0, self.length)
        q, dq, ddq = self.spline(s), self.spline(s, 1), self.spline(s, 2)
        sd, sdd = np.asarray(sd)[..., None], np.asarray(sdd)[..., None]
        return q, dq * sd, ddq * sd * sd + dq * sdd
