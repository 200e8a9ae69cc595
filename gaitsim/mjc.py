"""MuJoCo's C functions for numba-compiled code, resolved in MuJoCo's own shared library.

The kernels of `gaitsim.gaits.stance_kernel` and `replay.kernels` call MuJoCo's C API on the
``mjModel``/``mjData`` of the Python bindings (``MjModel._address``, ``MjData._address``)
without a C compiler: llvmlite loads the ``libmujoco.so`` that the ``mujoco`` wheel ships, and
each function is a numba ``ExternalFunction`` resolved by symbol. Pointers travel as integers
(the same register class in the C ABI); arrays go as ``array.ctypes.data``.
"""

from __future__ import annotations

import glob
import os

import llvmlite.binding
import mujoco
from numba import types

__all__ = [
    "com_pos",
    "com_vel",
    "crb",
    "factor_m",
    "full_m",
    "fwd_position",
    "fwd_velocity",
    "get_state",
    "inverse_fd",
    "inverse_skip",
    "jac_dot",
    "jac_site",
    "kinematics",
    "passive",
    "rne",
    "solve_m",
    "step1",
    "step2",
]

_LIB = sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco.so*")))
if not _LIB:  # pragma: no cover - every Linux wheel ships it
    raise ImportError("MuJoCo's shared library (libmujoco.so) was not found")
llvmlite.binding.load_library_permanently(_LIB[0])

_P = types.intp
_I = types.int32
_MD = types.void(_P, _P)  # f(const mjModel*, mjData*)

kinematics = types.ExternalFunction("mj_kinematics", _MD)
com_pos = types.ExternalFunction("mj_comPos", _MD)
crb = types.ExternalFunction("mj_crb", _MD)
factor_m = types.ExternalFunction("mj_factorM", _MD)
com_vel = types.ExternalFunction("mj_comVel", _MD)
fwd_position = types.ExternalFunction("mj_fwdPosition", _MD)
full_m = types.ExternalFunction("mj_fullM", types.void(_P, _P, _P))  # (m, d, dst)
fwd_velocity = types.ExternalFunction("mj_fwdVelocity", _MD)
passive = types.ExternalFunction("mj_passive", _MD)
step1 = types.ExternalFunction("mj_step1", _MD)
step2 = types.ExternalFunction("mj_step2", _MD)
rne = types.ExternalFunction("mj_rne", types.void(_P, _P, _I, _P))
jac_site = types.ExternalFunction("mj_jacSite", types.void(_P, _P, _P, _P, _I))
jac_dot = types.ExternalFunction("mj_jacDot", types.void(_P, _P, _P, _P, _P, _I))
solve_m = types.ExternalFunction("mj_solveM", types.void(_P, _P, _P, _P, _I))
get_state = types.ExternalFunction("mj_getState", types.void(_P, _P, _P, _I))
inverse_skip = types.ExternalFunction("mj_inverseSkip", types.void(_P, _P, _I, _I))
#: mjd_inverseFD(m, d, eps, flg_actuation, DfDq, DfDv, DfDa, DsDq, DsDv, DsDa, DmDq); 0 = NULL
inverse_fd = types.ExternalFunction(
    "mjd_inverseFD", types.void(_P, _P, types.float64, types.uint8, _P, _P, _P, _P, _P, _P, _P)
)
