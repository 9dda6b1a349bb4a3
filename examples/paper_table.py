# %% [markdown]
# # The paper's table from Python
# Both schemes of the paper on its task (mjforce compare paper), their metrics side by side.
# Cells in jupytext's percent format: open this file as a notebook, or run it as a script.
# MJFORCE_EXAMPLE_SECONDS shortens the runs (the tests use it).

# %%
import os

import mjforce

seconds = float(os.environ.get("MJFORCE_EXAMPLE_SECONDS", "10"))
runs = mjforce.compare(["paper-gpi", "paper-levant"], set={"simulation.duration_s": seconds})

# %%
for name, r in runs.items():
    m = r.metrics
    print(f"{name:13} {r.status:8} meets targets: {m['meets_targets']!s:5}  "
          f"position {1e3 * m['rms_position_error_m']:.3f} mm, force {m['rms_force_error_N']:.2f} N, "
          f"velocity {m['rms_velocity_error_rad_s']:.2e} rad/s")  # fmt: skip
