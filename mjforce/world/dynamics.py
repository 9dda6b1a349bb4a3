"""The analytic rigid-body model of an n-joint hinge robot, from Pinocchio.

This is the model the paper writes as eq. (1),

    H(q) qddot + C(q, qdot) qdot + g(q) = tau + J_phi^T(q) lambda - tau_F,
    tau_F = Fc sign(qdot) + D qdot,

and the only view of the robot that plugins (estimators, controllers) get:
they never see MuJoCo. Units are SI: rad, rad/s, N m, m, kg.

One Pinocchio ``Data`` is kept and reused, so no call allocates a model-sized
workspace.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

_WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class Dynamics:
    """H, C, g, D, Fc, tip kinematics and Jacobians of one robot.

    Args:
        model: a Pinocchio model whose joints are all 1-DOF hinges.
        tip_frame: name of the frame whose origin is the tip point.
    """

    def __init__(self, model: pin.Model, tip_frame: str) -> None:
        self.model = model
        self.data = model.createData()
        if not model.existFrame(tip_frame):
            raise ValueError(f"Pinocchio model has no frame {tip_frame!r}")
        self.tip_frame = tip_frame
        self._tip = model.getFrameId(tip_frame)
        self.n = int(model.nv)
        self._zero = np.zeros(self.n)
        self._lower = np.tril_indices(self.n, -1)
        #: viscous friction matrix D (N m s/rad), eq. (1)
        self.D = np.diag(np.asarray(model.damping, dtype=float))
        #: Coulomb friction levels Fc (N m), eq. (1)
        self.coulomb = np.asarray(model.friction, dtype=float).copy()

    # -- joint-space terms of eq. (1) ------------------------------------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """H(q), symmetric positive definite (Property 2.1), kg m^2."""
        H = pin.crba(self.model, self.data, q).copy()
        H[self._lower] = H.T[self._lower]  # crba fills the upper triangle only
        return H

    def coriolis_matrix(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """C(q, qdot) in the Christoffel form, so Hdot - 2C is skew (Property 2.2)."""
        return pin.computeCoriolisMatrix(self.model, self.data, q, qdot).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """g(q), N m."""
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    def bias(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """C(q, qdot) qdot + g(q), N m (Pinocchio's nonLinearEffects; the loop's model-terms
        stage calls the same function, so a plugin's reference and its kernel see the same bits)."""
        return pin.nonLinearEffects(self.model, self.data, q, qdot).copy()

    def acceleration(self, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """H^-1(q) (tau - C(q, qdot) qdot - g(q)), rad/s^2, by the ABA (O(n), no H formed).

        Joint friction is not included: pass it in tau (Pinocchio's ABA ignores damping).
        """
        return pin.aba(self.model, self.data, q, qdot, tau).copy()

    def friction(self, qdot: np.ndarray) -> np.ndarray:
        """The joint friction of eq. (1), N m (for sliding joints): its viscous term D qdot and
        its Coulomb term tau_F = Fc sign(qdot) together."""
        return self.coulomb * np.sign(qdot) + self.D @ qdot

    # -- tip kinematics ----------------------------------------------------
    def tip_position(self, q: np.ndarray) -> np.ndarray:
        """Tip point in the world frame, m."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self._tip].translation.copy()

    def tip_jacobian(self, q: np.ndarray) -> np.ndarray:
        """J(q): 3 x n linear Jacobian of the tip point in world axes, m/rad."""
        J = pin.computeFrameJacobian(self.model, self.data, q, self._tip, _WORLD)
        return J[:3].copy()

    def tip_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The tip frame's origin (m) and rotation matrix, world frame."""
        pin.framesForwardKinematics(self.model, self.data, q)
        M = self.data.oMf[self._tip]
        return M.translation.copy(), M.rotation.copy()

    def tip_jacobian6(self, q: np.ndarray) -> np.ndarray:
        """6 x n: the tip frame's linear then angular velocity Jacobian, world axes."""
        return pin.computeFrameJacobian(self.model, self.data, q, self._tip, _WORLD).copy()

    def tip_jdot_qdot(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """Jdot(q, qdot) qdot: the tip's acceleration at qddot = 0, m/s^2."""
        pin.forwardKinematics(self.model, self.data, q, qdot, self._zero)
        acc = pin.getFrameClassicalAcceleration(self.model, self.data, self._tip, _WORLD)
        return acc.linear.copy()

    def joint_positions(self, q: np.ndarray) -> np.ndarray:
        """Origins of every joint, then the tip, in the world frame: (n + 1) x 3, m."""
        pin.framesForwardKinematics(self.model, self.data, q)
        pts = [self.data.oMi[j].translation for j in range(1, self.model.njoints)]
        pts.append(self.data.oMf[self._tip].translation)
        return np.array(pts)
