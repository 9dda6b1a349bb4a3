# %% [markdown]
# # The UR5 on a sphere
# example-robot-data's UR5 slides its tool along a great circle of a sphere with the paper's
# force profile, in the GPI scheme; the tip's path and force come back as numpy arrays.

# %%
import os

import numpy as np

import mjforce

seconds = float(os.environ.get("MJFORCE_EXAMPLE_SECONDS", "10"))
r = mjforce.run("ur5-sphere-gpi", set={"simulation.duration_s": seconds})

# %%
s = r.series
centre = np.array(r.scenario["surface.position"])
radius = np.linalg.norm(s["x_m"] - centre, axis=1)
print(f"{r.status}; meets the targets: {r.metrics['meets_targets']}")
print(f"tip distance from the sphere's centre: {radius.min():.5f} to {radius.max():.5f} m (radius 0.15 m)")
print(f"force: desired {s['force_d_N'][-1]:.1f} N, measured {s['force_N'][-1]:.1f} N at t = {s['t_s'][-1]:.2f} s")
