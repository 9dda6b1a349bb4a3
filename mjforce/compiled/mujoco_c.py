"""MuJoCo's C API called from compiled code: the functions a control step needs, bound by name.

The Python bindings (``mujoco.mj_forward(m, d)``) cost about a microsecond a call in
Python; the same C functions called from a numba function cost nothing beyond their work.
The wheel ships its library (``mujoco/libmujoco.so.<version>``, a .dylib or a .dll) and its
headers, so the functions are found by name and checked before use:

1. the library's ``mj_version()`` is the Python package's (the same build);
2. each function's declaration in the installed ``mujoco/include/mujoco/mujoco.h`` is the
   signature bound here (``SIGNATURES``), so a changed API is not called wrongly;
3. at start, a forward and two steps through the Python bindings, then through the C path,
   from copies of a state, give the same bits (``self_test``).

If a check fails the loop calls the Python bindings, with one warning line saying why;
``MJFORCE_MUJOCO_C=0`` turns the C path off. The calls go through ``call2``, an intrinsic that
calls a function's address given at run time (not a ctypes object frozen into the compiled
code), so the compiled stages that use it stay cached on disk like every other.

Engine errors. An error inside a step (``mju_error``) cannot come back through compiled code:
the bindings turn it into ``FatalError`` by a ``longjmp`` to the C++ wrapper of each call,
which a call from numba does not have, so MuJoCo prints the error and the process exits (the
run's outputs lost). Once a model has stepped, what can still raise one in a step is its memory
(the arena and stack of ``<size memory>``) running out. So the C path is used only while MuJoCo's memory use
stays under ``MEMORY_SHARE`` of it (``memory_ok``: after the self-test, whose bindings' steps
come first so that a model that does not fit raises ``FatalError`` as always, and then every
50 steps); past it the run goes on through the bindings. A contact-rich model whose use jumps
from under a quarter to over all of it within 50 steps would still end the process; the
built-in scenes use 3-8 KB of MuJoCo's 13.6 MB.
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

#: the functions bound, with their declarations in mujoco.h (whitespace normalised)
SIGNATURES = {
    "mj_forward": "MJAPI void mj_forward(const mjModel* m, mjData* d);",
    "mj_step": "MJAPI void mj_step(const mjModel* m, mjData* d);",
    "mj_step2": "MJAPI void mj_step2(const mjModel* m, mjData* d);",
}
#: set to 0 not to call MuJoCo's C API from the compiled stages (module docstring)
ENV = "MJFORCE_MUJOCO_C"
OFF = f"{ENV}=0"
#: the share of MuJoCo's memory (``mjData.narena``) its high-water marks may reach on the C path
MEMORY_SHARE = 0.25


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

    if os.environ.get(ENV, "1") == "0":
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
    bindings' bits; else what differed. The bindings' steps come first: an engine error (a model
    whose memory is too small) raises there, and the C path is not taken."""
    import mujoco

    a, b = mujoco.MjData(model), mujoco.MjData(model)
    for d in (a, b):
        mujoco.mj_copyData(d, model, data)
        d.ctrl[:] = 0.1  # a torque, so that the steps move something
    try:
        mujoco.mj_forward(model, b)
        mujoco.mj_step(model, b)
        mujoco.mj_step(model, b)
    except mujoco.FatalError as e:
        return f"MuJoCo's own steps failed: {e}"
    if not memory_ok(b):
        return f"MuJoCo's memory more than {MEMORY_SHARE:.0%} used"
    # the bound functions at their addresses (through ctypes: no compiling for a self-test)
    forward, step = (ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)(f) for f in (api.forward, api.step))
    for f in (forward, step, step):
        f(model._address, a._address)
    for name in ("qpos", "qvel", "qacc", "time"):
        if not np.array_equal(getattr(a, name), getattr(b, name)):
            return f"d.{name} differs from the Python bindings' after a forward and two steps"
    return ""


def memory_ok(data: object) -> bool:
    """Whether MuJoCo's memory use so far (its arena's and stack's high-water marks) is within
    MEMORY_SHARE of its memory: the C path's guard against an engine error (module docstring)."""
    return data.maxuse_arena + data.maxuse_stack <= MEMORY_SHARE * data.narena


_bound: dict[str, tuple[CApi | None, str]] = {}


def api() -> tuple[CApi | None, str]:
    """``bind()``, once a process (for each value of the switch)."""
    key = os.environ.get(ENV, "1")
    if key not in _bound:
        _bound[key] = bind()
    return _bound[key]
