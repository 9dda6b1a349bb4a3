# %% [markdown]
# # A study of one's own, and its map
# The Levant scheme's force error over the surface friction and the contact's friction damping,
# written as a study file and run with mjforce.sweep; then the map drawn from the rows.

# %%
import os
import tempfile
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import mjforce

seconds = float(os.environ.get("MJFORCE_EXAMPLE_SECONDS", "10"))
folder = Path(tempfile.mkdtemp(prefix="mjforce-study-"))
study = folder / "friction.toml"
study.write_text(f"""
description = "Levant scheme: surface friction against the contact's friction damping"
scenario = "paper-levant"
[set]
"simulation.duration_s" = {seconds}
"simulation.record_every" = 10
[axes]
"surface.friction" = [0.1, 0.3]
"contact.friction_damping_per_s" = [30.0, 100.0]
""")
rows = mjforce.sweep(study, folder / "out")

# %%
mus = sorted({r["surface.friction"] for r in rows})
dampings = sorted({r["contact.friction_damping_per_s"] for r in rows})
grid = np.array([[next(r["rms_force_error_N"] for r in rows if r["surface.friction"] == mu
                       and r["contact.friction_damping_per_s"] == b) for mu in mus] for b in dampings])  # fmt: skip
fig = Figure(figsize=(5, 4))
ax = fig.subplots()
im = ax.imshow(grid, origin="lower", aspect="auto")
ax.set_xticks(range(len(mus)), [str(m) for m in mus])
ax.set_yticks(range(len(dampings)), [str(b) for b in dampings])
ax.set_xlabel("surface.friction")
ax.set_ylabel("contact.friction_damping_per_s [1/s]")
fig.colorbar(im, ax=ax, label="RMS force error [N]")
fig.savefig(folder / "map.png")
print("map:", folder / "map.png", "| the study's own figures:", folder / "out" / "figures")
