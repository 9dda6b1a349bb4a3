"""The rigid-constraint contact force of model (1): the Lagrange multiplier when phi(q) = 0.

With the tip held on the surface, d(x(q)) = 0 for the signed distance d,
and differentiating twice,

    J_phi qddot + n^T Jdot qdot + xdot_t^T (dn/dx) xdot_t = 0,    J_phi = n^T J  (eq. 4),

where n is the unit outward normal and xdot_t the tip's tangential velocity;
the last term is |xdot_t|^2 / rho on a circle or sphere of radius rho, 0 on a
plane, and the part of xdot_t round the axis squared over rho on a cylinder
(``Surface.curvature_term``). Substituting qddot from eq. (1) gives
the multiplier lambda (N, > 0 when the surface pushes the tip outward):

    lambda = -(J_phi H^-1 J_phi^T)^-1 [J_phi H^-1 (tau - C qdot - g - tau_F) + n^T Jdot qdot
             + |xdot_t|^2 / rho].

This is what MuJoCo's soft contact should approach when it is tuned stiff,
and the tests hold them together.
"""

from __future__ import annotations

import numpy as np

from mjforce.world.dynamics import Dynamics
from mjforce.world.surface import Surface


def contact_multiplier(
    dyn: Dynamics,
    surface: Surface,
    q: np.ndarray,
    qdot: np.ndarray,
    tau: np.ndarray,
    tau_friction: np.ndarray | None = None,
) -> float:
    """lambda of eq. (1) for a tip on the surface, N.

    Args:
        tau_friction: the joint friction torque tau_F, N m; default D qdot (no Coulomb part).
    """
    dim = surface.dim
    x = dyn.tip_position(q)[:dim]
    J = dyn.tip_jacobian(q)[:dim]
    n = surface.normal(x)
    Jphi = n @ J
    H = dyn.mass_matrix(q)
    tau_f = dyn.D @ qdot if tau_friction is None else tau_friction
    rhs = tau - dyn.bias(q, qdot) - tau_f
    xdot = J @ qdot
    xdot_t = xdot - n * (n @ xdot)
    drift = n @ dyn.tip_jdot_qdot(q, qdot)[:dim] + surface.curvature_term(x, xdot_t)
    Hinv_Jt = np.linalg.solve(H, Jphi)
    return float(-(Jphi @ np.linalg.solve(H, rhs) + drift) / (Jphi @ Hinv_Jt))
