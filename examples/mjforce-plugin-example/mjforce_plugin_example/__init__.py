"""An alpha-beta tracking filter for the joint velocity: a plugin package that uses only
``mjforce.plugins`` (the plugin authors' surface).

Per joint, each control period tau (Kalata's alpha-beta filter):

    q^-   = q^ + tau v^              (predict)
    r     = q_meas - q^-             (residual)
    q^    = q^- + alpha r
    v^    = v^ + (beta / tau) r

It has a Python ``update()`` (the reference) and a compiled ``kernel()`` that gives the same
bits: mjforce runs whichever path the scenario's loop asks for.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjforce import plugins
from mjforce.plugins import signals as S


@dataclass(frozen=True)
class AlphaBetaConfig:
    """Parameters of the alpha-beta filter.

    Attributes:
        alpha: position gain, 0 < alpha <= 1 (dimensionless).
        beta: velocity gain, 0 < beta <= 2 (dimensionless; stable for beta < 4 - 2 alpha).
    """

    alpha: float = 0.5
    beta: float = 0.1

    def __post_init__(self) -> None:
        plugins.positive_number("alpha", self.alpha)
        plugins.positive_number("beta", self.beta)
        if not self.alpha <= 1.0 or not self.beta < 4.0 - 2.0 * self.alpha:
            raise ValueError(f"alpha <= 1 and beta < 4 - 2 alpha keep the filter stable, got {self.alpha}, {self.beta}")


class AlphaBeta(plugins.Estimator):
    """Velocity from joint positions by an alpha-beta tracking filter."""

    Config = AlphaBetaConfig

    def __init__(self, config: AlphaBetaConfig, context: plugins.EstimatorContext) -> None:
        super().__init__(config, context)
        self.reset()

    def reset(self) -> None:
        self._q: np.ndarray | None = None
        self._v = np.zeros(self.context.n)

    def update(self, m: plugins.Measurement) -> plugins.Estimate:
        q = np.asarray(m.q, dtype=float)
        c, tau = self.config, self.context.dt
        if self._q is None:
            self._q = q.copy()
        else:
            predicted = self._q + tau * self._v
            r = q - predicted
            self._q = predicted + c.alpha * r
            self._v = self._v + (c.beta / tau) * r
        return plugins.Estimate(qdot=self._v.copy())

    def kernel(self) -> plugins.Kernel:
        # params: [tau, alpha, beta]; state: [started, q^ (n), v^ (n)]
        c = self.config
        params = np.array([self.context.dt, c.alpha, c.beta])
        return plugins.Kernel(_alpha_beta_step, params, np.zeros(1 + 2 * self.context.n))


@plugins.jit
def _alpha_beta_step(bus: np.ndarray, L: np.ndarray, params: np.ndarray, state: np.ndarray) -> None:
    """``AlphaBeta.update``, compiled: the same arithmetic in the same order."""
    n = L[S.N_JOINTS]
    tau, alpha, beta = params[0], params[1], params[2]
    q, v_out = plugins.part(bus, L, S.Q_MEAS, n), plugins.part(bus, L, S.QDOT_HAT, n)
    q_hat, v_hat = state[1 : 1 + n], state[1 + n : 1 + 2 * n]
    for j in range(n):
        if state[0] == 0.0:
            q_hat[j] = q[j]
        else:
            predicted = q_hat[j] + tau * v_hat[j]
            r = q[j] - predicted
            q_hat[j] = predicted + alpha * r
            v_hat[j] = v_hat[j] + (beta / tau) * r
        v_out[j] = v_hat[j]
    state[0] = 1.0
    bus[L[S.F_HAT]] = np.nan
    plugins.part(bus, L, S.NORMAL_HAT, L[S.DIM])[:] = np.nan
