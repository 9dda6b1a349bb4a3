"""Whether a control step ends the run, in words.

The compiled record stage (``compiled_stages.post``) checks every step and
returns a code; only when the code is not OK does Python look closer, here, to
say what happened: a state or estimate not finite, a joint faster than the
bound, a bad state MuJoCo reset, or the contact lost for the limit's length.
"""

from __future__ import annotations

import mujoco
import numpy as np

from mjforce.compiled import signals as S
from mjforce.engine.compiled_stages import NOT_FINITE, RESET, TOO_FAST

_BAD_STATE_NAMES = (
    mujoco.mjtWarning.mjWARN_BADCTRL,  # a torque MuJoCo refused (and replaced by zero)
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQPOS,
)
_BAD_STATE = np.array([int(w) for w in _BAD_STATE_NAMES])
_FINITE = (("joint position", S.Q), ("joint velocity", S.QDOT), ("torque", S.TAU), ("velocity estimate", S.QDOT_HAT))


def divergence(code: int, bus: np.ndarray, sl: dict[int, slice], vmax_rad_s: float, d: mujoco.MjData) -> str:
    """Why the run must stop now, or "": the compiled check's code, with the detail from the
    step vector (``sl``: each signal's slice) and MuJoCo's warnings."""
    if code == NOT_FINITE:
        for name, sig in _FINITE:
            if not np.all(np.isfinite(bus[sl[sig]])):
                return f"{name} is not finite"
    if code == TOO_FAST:
        fastest = float(np.max(np.abs(bus[sl[S.QDOT]])))
        return f"joint velocity {fastest:.6g} rad/s exceeds the bound {vmax_rad_s:g} rad/s"  # 50.0012 > 50, said
    # on a bad state MuJoCo warns and resets the data, which sets its clock back to 0
    if code == RESET or d.warning.number[_BAD_STATE].any():
        w = next((w for w in _BAD_STATE_NAMES if d.warning.number[int(w)] > 0), None)
        what = w.name if w is not None else "a reset of the simulation"
        return f"MuJoCo warning {what} (the physics became unstable)"
    return ""


def contact_lost(out_of_contact_s: float, t_s: float) -> str:
    """The contact-loss message: the time out of contact in all, by now."""
    return f"out of contact for {out_of_contact_s:.3g} s in all by t = {t_s:.3f} s"
