"""MuJoCo's C API called from compiled code: the functions a control step needs, bound by name.

The Python bindings (``mujoco.mj_forward(m, d)``) cost about a microsecond a call in
Python; the same C functions called from a numba function cost nothing beyond their work.
The wheel ships its library (``mujoco/libmujoco.so.<version>``, a .dylib or a .dll) and its
headers, so the functions are found by name and checked before use:

1. the library's ``mj_version()`` is the Python package's (the same build);
2. each function's declaration in the installed ``mujoco/include/mujoco/mujoco.h`` is the
   signature bound here (``SIGNATURES``), so a changed API is not called wrongly;
3. at start, one step through the C path, from a copy of a state, gives the Python
   bindings' bits (``self_test``).

Not yet the default: set ``MJFORCE_MUJOCO_C=1`` to use it. An engine error inside a step
(``mju_error``: MuJoCo's stack or arena too small, say) is turned into a Python exception by
the bindings' error handler, a C++ throw, which cannot unwind through numba's frames: through
the C path MuJoCo prints it and the process exits, and the run's outputs are lost, where the
bindings' path keeps what was recorded. (Seen: a model with ``<size memory="3K"/>`` raises
``FatalError`` through the bindings, exits 1 through here.) If a check fails the loop calls the
Python bindings, with one warning line saying why. The calls go through ``call2``, an intrinsic that calls a
function's address given at run time (not a ctypes object frozen into the compiled code),
so the compiled stages that use it stay cached on disk like every other.
"""

from __future__ import annotations

import ctypes
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from mjforce.compiled.kernel import jit

#: the functions bound, with their declarations in mujoco.h (whitespace normalised)
SIGNATURES = {
    "mj_forward": "MJAPI void mj_forward(const mjModel* m, mjData* d);",
    "mj_step": "MJAPI void mj_step(const mjModel* m, mjData* d);",
    "mj_step2": "MJAPI void mj_step2(const mjModel* m, mjData* d);",
}
#: set to 1 to call MuJoCo's C API from the compiled stages (module docstring: not yet the default)
ENV = "MJFORCE_MUJOCO_C"
OFF = f"{ENV} is not 1"


@intrinsic
def call2(typingctx, fn, a, b):
    """Call the C function at address ``fn`` as void fn(void*, void*), with the addresses a and b
    (integers): how the compiled stages call MuJoCo's C API."""
    sig = types.void(types.intp, types.intp, types.intp)

    def codegen(context, builder, signature, args):
        address, pa, pb = args
        voidptr = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [voidptr, voidptr])
        builder.call(builder.inttoptr(address, fnty.as_pointer()),
                     [builder.inttoptr(pa, voidptr), builder.inttoptr(pb, voidptr)])  # fmt: skip
        return context.get_dummy_value()

    return sig, codegen


@dataclass(frozen=True)
class CApi:
    """The bound functions' addresses (integers, for ``call2``)."""

    forward: int
    step: int
    step2: int


def library_path() -> Path | None:
    """The MuJoCo library the Python package ships, or None."""
    import mujoco

    folder = Path(mujoco.__file__).parent
    patterns = {"win32": "mujoco*.dll", "darwin": "libmujoco*.dylib"}.get(sys.platform, "libmujoco.so*")
    found = sorted(folder.glob(patterns))
    return found[0] if found else None


def header_mismatches(header: Path) -> list[str]:
    """The bound functions whose declaration in the header is not SIGNATURES' (or is missing)."""
    text = " ".join(header.read_text(errors="replace").split())
    out = []
    for name, signature in SIGNATURES.items():
        declared = re.search(rf"MJAPI [^;()]*\b{name}\([^;]*\);", text)
        if declared is None or declared.group(0) != signature:
            out.append(f"{name}: {declared.group(0) if declared else 'not declared'}")
    return out


def bind() -> tuple[CApi | None, str]:
    """(the bound API, "") or (None, why not): the library found, its version and the
    header's declarations checked (module docstring)."""
    import mujoco

    if os.environ.get(ENV, "0") != "1":
        return None, OFF
    path = library_path()
    if path is None:
        return None, f"no MuJoCo library beside {Path(mujoco.__file__).parent}"
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as e:
        return None, f"{path.name} does not load ({e})"
    lib.mj_version.restype, lib.mj_version.argtypes = ctypes.c_int, []
    if lib.mj_version() != mujoco.mj_version():
        return None, f"{path.name} is version {lib.mj_version()}, the Python package {mujoco.mj_version()}"
    header = Path(mujoco.__file__).parent / "include" / "mujoco" / "mujoco.h"
    if not header.is_file():
        return None, f"no header at {header}"
    wrong = header_mismatches(header)
    if wrong:
        return None, f"{header.name} declares {'; '.join(wrong)}"
    address = {name: ctypes.cast(getattr(lib, name), ctypes.c_void_p).value for name in SIGNATURES}
    if not all(address.values()):
        return None, "a function has no address"
    return CApi(address["mj_forward"], address["mj_step"], address["mj_step2"]), ""


def self_test(api: CApi, model: object, data: object) -> str:
    """ "" if a forward and two steps through the C path, from a copy of ``data``, give the Python
    bindings' bits; else what differed."""
    import mujoco

    a, b = mujoco.MjData(model), mujoco.MjData(model)
    for d in (a, b):
        mujoco.mj_copyData(d, model, data)
        d.ctrl[:] = 0.1  # a torque, so that the steps move something
    _steps(api.forward, api.step, model._address, a._address)
    mujoco.mj_forward(model, b)
    mujoco.mj_step(model, b)
    mujoco.mj_step(model, b)
    for name in ("qpos", "qvel", "qacc", "time"):
        if not np.array_equal(getattr(a, name), getattr(b, name)):
            return f"d.{name} differs from the Python bindings' after a forward and two steps"
    return ""


@jit
def _steps(forward: int, step: int, m: int, d: int) -> None:
    """The self-test's calls: a forward and two steps."""
    call2(forward, m, d)
    call2(step, m, d)
    call2(step, m, d)


_bound: dict[str, tuple[CApi | None, str]] = {}


def api() -> tuple[CApi | None, str]:
    """``bind()``, once a process (for each value of the switch)."""
    key = os.environ.get(ENV, "0")
    if key not in _bound:
        _bound[key] = bind()
    return _bound[key]
