"""Small-oscillation measurements on the MuJoCo models themselves.

The arm of a biped swinging about its shoulder with the trunk held fixed is a physical pendulum
whose period Kaddar gives in closed form (eqs 20, 22). Measuring it from a MuJoCo simulation
checks masses, COM positions, inertias and the shoulder spring of the compiled model at once.
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np

from gaitsim.models import Biped

__all__ = ["fixed_trunk_model", "measure_arm_period"]

_DT = 5e-4  # s, RK4 step for the measurement (period error < 1e-6 relative)


def fixed_trunk_model(biped: Biped) -> mujoco.MjModel:
    """Returns the biped's scene with the planar root removed: the trunk is welded to the world."""
    spec = biped.spec.copy()
    spec.compile()  # compile before deleting joints so the keyframes are remapped
    for name in ("rootx", "rootz", "rooty"):
        if name in biped.joint_names:
            spec.delete(spec.joint(name))
    model = spec.compile()
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    model.opt.timestep = _DT
    return model


def measure_arm_period(biped: Biped, *, amplitude: float = 0.01, periods: int = 3) -> float:
    """Measures the period in s of the left arm swinging about the shoulder, trunk fixed.

    The arm starts at rest at ``amplitude`` rad from its spring reference (along the trunk);
    the period is the mean spacing of interpolated upward zero crossings of the shoulder angle.

    Raises:
        ValueError: the model has no shoulder joint (bound arms), or the arm never oscillates.
    """
    if "left_shoulder" not in biped.joint_names:
        raise ValueError(f"{biped.name!r} variant {dict(biped.variant)} has no shoulder joint")
    model = fixed_trunk_model(biped)
    data = mujoco.MjData(model)
    adr = model.jnt_qposadr[model.joint("left_shoulder").id]
    data.qpos[adr] = amplitude
    mujoco.mj_forward(model, data)
    crossings: list[float] = []
    prev_t, prev_q = data.time, data.qpos[adr]
    horizon = 20.0  # s, far more than `periods` periods of any arm here
    while data.time < horizon and len(crossings) <= periods:
        mujoco.mj_step(model, data)
        q = data.qpos[adr]
        if prev_q < 0.0 <= q:
            crossings.append(prev_t + (data.time - prev_t) * (-prev_q) / (q - prev_q))
        prev_t, prev_q = data.time, q
    if len(crossings) < 2:
        raise ValueError("the arm did not oscillate")
    return float(np.mean(np.diff(crossings)))


def resonant_springs(
    period: Callable[[float], float], T: float, k_max: float, n_max: int = 12
) -> list[tuple[int, float]]:
    """The springs k_n at which 2T = n T_o(k) (eq. 23), from T_o(k) of eq. (22).

    1/T_o^2 = (m g l + k) / (4 pi^2 I_s) is linear in k, so two evaluations of ``period`` fix it.
    Returns (n, k_n) for the k_n in [0, k_max].
    """
    a = 1.0 / period(0.0) ** 2
    slope = (1.0 / period(1.0) ** 2 - a) / 1.0
    out = []
    for n in range(1, n_max + 1):
        k = ((n / (2.0 * T)) ** 2 - a) / slope
        if 0.0 <= k <= k_max:
            out.append((n, k))
    return out


def kaddar9_arm_period(k: float) -> float:
    """T_o(k) of a kaddar9 arm with shoulder spring k (Kaddar et al. 2015, eq. 22), s."""
    from gaitsim import models

    return float(models.summary(models.load_model("kaddar9", arms="passive", k=k))["arm_period"])
