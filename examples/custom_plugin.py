# %% [markdown]
# # A plugin of one's own
# A velocity estimator written here, registered for this session and run by name against the
# paper's Levant differentiator (mjforce.plugins holds everything a plugin needs).

# %%
import os
from dataclasses import dataclass

import numpy as np

import mjforce
from mjforce import plugins

seconds = float(os.environ.get("MJFORCE_EXAMPLE_SECONDS", "10"))


@dataclass(frozen=True)
class SmoothedDifferenceConfig:
    """Parameters of the smoothed backward difference.

    Attributes:
        smoothing: weight of the previous estimate, 0 <= smoothing < 1 (dimensionless).
    """

    smoothing: float = 0.5


class SmoothedDifference(plugins.Estimator):
    """The backward difference of the measured positions, low-passed by exponential smoothing."""

    Config = SmoothedDifferenceConfig

    def reset(self) -> None:
        self.q = None
        self.v = np.zeros(self.context.n)

    def update(self, m: plugins.Measurement) -> plugins.Estimate:
        q = np.asarray(m.q, dtype=float)
        if self.q is not None:
            raw = (q - self.q) / self.context.dt
            self.v = self.config.smoothing * self.v + (1.0 - self.config.smoothing) * raw
        self.q = q.copy()
        return plugins.Estimate(qdot=self.v.copy())


plugins.register("estimator", "smoothed-difference", SmoothedDifference)

# %%
for estimator in ("levant", "smoothed-difference"):
    r = mjforce.run("paper-levant", set={"estimator.name": estimator, "simulation.duration_s": seconds})
    m = r.metrics
    print(f"{estimator:20} {r.status}: velocity error {m['rms_velocity_error_rad_s']:.2e} rad/s, "
          f"force {m['rms_force_error_N']:.2f} N, loop {m['loop']}")  # fmt: skip
