"""Physical parameters of the three bipeds, each tagged with its source.

Every number here is a row of its model card's table "Parameters" (``mjcf/<model>/README.md``,
checked by ``tests/test_self_contained.py``): ``P`` printed in the paper, ``D`` derived
arithmetic, ``C`` a modelling choice. The MJCF files in ``mjcf/`` carry the default values; the
variant builders of `gaitsim.models` apply the other rows with `mujoco.MjSpec`. Lengths in m,
masses in kg, inertias about the centre of mass in kg*m^2, stiffness in N*m/rad.
"""

from __future__ import annotations

import dataclasses
import math

__all__ = [
    "GRAVITY",
    "Param",
    "AOUSTIN7_COMMON",
    "AOUSTIN7_SETS",
    "AOUSTIN7_DEFAULT_SET",
    "KADDAR9",
    "KADDAR9_ARM_MODES",
    "ROUSSEL4",
    "pendulum_period",
]

GRAVITY = 9.81  # m/s^2, a choice (no paper states it); the model cards' row `g`


@dataclasses.dataclass(frozen=True)
class Param:
    """One parameter row: symbol, value, unit, meaning and source tag (P, D or C)."""

    symbol: str
    value: float
    unit: str
    meaning: str
    source: str


# --- aoustin7: Aoustin & Formal'skii (2008), sec. II-C ------------------------------------------
AOUSTIN7_COMMON: dict[str, Param] = {
    p.symbol: p
    for p in [
        Param("m1", 4.6, "kg", "shin mass (m1 = m5)", "P II-C"),
        Param("m2", 8.6, "kg", "thigh mass (m2 = m4)", "P II-C"),
        Param("l1", 0.497, "m", "shin length, knee to point foot (l1 = l5)", "P II-C"),
        Param("l2", 0.41, "m", "thigh length (l2 = l4)", "P II-C"),
        Param("l3", 0.625, "m", "trunk length, hip to neck", "P II-C"),
        Param("l6", 0.66, "m", "arm length (l6 = l7)", "P II-C"),
        Param("s1", 0.324, "m", "shin COM distance from the knee (s1 = s5)", "P II-C"),
        Param("s2", 0.18, "m", "thigh COM distance from the hip (s2 = s4)", "P II-C"),
        Param("s3", 0.386, "m", "trunk COM distance above the hip", "P II-C"),
        Param("s6", 0.33, "m", "arm COM distance from the shoulder (s6 = s7)", "P II-C"),
        Param("sb", 0.35, "m", "shoulder height above the hip on the trunk axis", "P II-C"),
        Param("B1", 0.0521, "kg*m^2", "shin inertia about its COM (B1 = B5)", "P II-C"),
        Param("mu", 1.0, "-", "floor friction coefficient (paper assumes no slip)", "C"),
        Param("r_foot", 0.005, "m", "point-foot sphere radius (bottom at l1)", "C"),
    ]
}

# m3, m6 = m7, B2 = B4, B3, B6 = B7 of each parameter set (mjcf/aoustin7/README.md, "Parameters").
AOUSTIN7_SETS: dict[str, dict[str, Param]] = {
    "winter": {
        p.symbol: p
        for p in [
            Param("m3", 41.1, "kg", "trunk mass (75 kg kept, remainder)", "C winter"),
            Param("m6", 3.75, "kg", "arm mass, 5 % of body mass (m6 = m7)", "C winter"),
            Param("B2", 0.151, "kg*m^2", "thigh inertia, Winter radius of gyration", "C winter"),
            Param("B3", 2.64, "kg*m^2", "trunk inertia, Winter radius of gyration", "C winter"),
            Param("B6", 0.1725, "kg*m^2", "arm inertia, Winter radius of gyration", "C winter"),
        ]
    },
    "printed": {
        p.symbol: p
        for p in [
            Param("m3", 16.5, "kg", "trunk mass as printed", "P II-C"),
            Param("m6", 3.75, "kg", "arm mass (not printed; forced to 3.75 kg)", "C printed"),
            Param("B2", 0.7414, "kg*m^2", "thigh inertia as printed", "P II-C"),
            Param("B3", 11.3, "kg*m^2", "trunk inertia as printed", "P II-C"),
            Param("B6", 0.7414, "kg*m^2", "arm inertia as printed", "P II-C"),
        ]
    },
    "decimal": {
        p.symbol: p
        for p in [
            Param("m3", 41.1, "kg", "trunk mass (75 kg kept)", "C decimal"),
            Param("m6", 3.75, "kg", "arm mass, 5 % of body mass", "C decimal"),
            Param("B2", 0.07414, "kg*m^2", "printed B2 with a slipped decimal point", "C decimal"),
            Param("B3", 1.13, "kg*m^2", "printed B3 with a slipped decimal point", "C decimal"),
            Param("B6", 0.07414, "kg*m^2", "printed B6 with a slipped decimal point", "C decimal"),
        ]
    },
}
AOUSTIN7_DEFAULT_SET = "winter"  # kept by the arm-amplitude comparison, mjcf/aoustin7/README.md

# --- kaddar9: Kaddar, Aoustin & Chevallereau (2015), Table 1 ------------------------------------
KADDAR9: dict[str, Param] = {
    p.symbol: p
    for p in [
        Param("m_foot", 0.678, "kg", "foot mass", "P Table 1"),
        Param("L_p", 0.207, "m", "foot length, heel to toe", "P Table 1"),
        Param("h_p", 0.06425, "m", "ankle height above the sole", "P Table 1"),
        Param("l_p", 0.072, "m", "ankle to heel, horizontal", "P Table 1"),
        Param("l_d", 0.135, "m", "ankle to toe, horizontal (L_p - l_p)", "D"),
        Param("sp_x", 0.0135, "m", "foot COM forward of the ankle", "P Table 1"),
        Param("sp_y", 0.03212, "m", "foot COM below the ankle", "P Table 1"),
        Param("I_foot", 0.00175, "kg*m^2", "foot inertia about its COM", "P Table 1"),
        Param("m_tibia", 2.188, "kg", "tibia mass", "P Table 1"),
        Param("l_tibia", 0.392, "m", "tibia length", "P Table 1"),
        Param("s_tibia", 0.1685, "m", "tibia COM distance from the knee", "P Table 1"),
        Param("I_tibia", 0.0276, "kg*m^2", "tibia inertia about its COM", "P Table 1"),
        Param("m_femur", 5.025, "kg", "femur mass", "P Table 1"),
        Param("l_femur", 0.392, "m", "femur length", "P Table 1"),
        Param("s_femur", 0.1685, "m", "femur COM distance from the hip", "P Table 1"),
        Param("I_femur", 0.0664, "kg*m^2", "femur inertia about its COM", "P Table 1"),
        Param("m_trunk", 24.97, "kg", "trunk + head mass", "P Table 1"),
        Param("l_trunk", 0.5428, "m", "trunk + head length", "P Table 1"),
        Param("s_trunk", 0.2013, "m", "trunk COM distance above the hip", "P Table 1"),
        Param("I_trunk", 0.6848, "kg*m^2", "trunk inertia about its COM", "P Table 1"),
        Param("m_arm", 2.15, "kg", "arm mass", "P Table 1"),
        Param("l_arm", 0.586, "m", "arm length", "P Table 1"),
        Param("s_arm", 0.2418, "m", "arm COM distance from the shoulder", "P Table 1"),
        Param("I_arm", 0.0578, "kg*m^2", "arm inertia about its COM", "P Table 1"),
        Param("h_shoulder", 0.29, "m", "shoulder height above the hip (paper silent)", "C"),
        Param("mu", 0.7, "-", "friction coefficient, optimiser and floor", "C"),
        Param("r_contact", 0.0005, "m", "heel/toe contact sphere radius (bottom on the sole)", "C"),
    ]
}
KADDAR9_ARM_MODES = ("active", "bound", "passive")

# --- roussel4: Roussel, Canudas-de-Wit & Goswami (1998); Winter anthropometry -------------------
ROUSSEL4: dict[str, Param] = {
    p.symbol: p
    for p in [
        Param("l_thigh", 0.4288, "m", "thigh length (Winter, 1.75 m)", "C"),
        Param("m_thigh", 7.5, "kg", "thigh mass (Winter, 75 kg)", "C"),
        Param("s_thigh", 0.1856, "m", "thigh COM distance from the hip", "C"),
        Param("I_thigh", 0.1438, "kg*m^2", "thigh inertia about its COM", "C"),
        Param("l_shank", 0.4305, "m", "shank length", "C"),
        Param("m_shank", 3.4875, "kg", "shank mass", "C"),
        Param("s_shank", 0.1864, "m", "shank COM distance from the knee", "C"),
        Param("I_shank", 0.0589, "kg*m^2", "shank inertia about its COM", "C"),
        Param("m_trunk", 50.85, "kg", "trunk: point mass at the hip, held upright", "C"),
        Param("S", 0.6, "m", "step length of the paper's problem", "P"),
        Param("T", 1.0, "s", "step period of the paper's problem", "P"),
        Param("mu", 1.0, "-", "floor friction coefficient", "C"),
        Param("r_foot", 0.005, "m", "massless point-foot sphere radius", "C"),
    ]
}


def pendulum_period(
    *, inertia_com: float, mass: float, com_distance: float, k: float = 0.0
) -> float:
    """Returns the small-oscillation period in s of a link swinging about a fixed pivot.

    Kaddar eqs (20) and (22): T_o = 2*pi*sqrt(I_s / (m g l + k)) with I_s = I + m l^2.

    Args:
        inertia_com: inertia about the centre of mass, kg*m^2.
        mass: link mass, kg.
        com_distance: pivot to centre of mass, m.
        k: torsional spring stiffness at the pivot, N*m/rad.
    """
    i_pivot = inertia_com + mass * com_distance**2
    return 2.0 * math.pi * math.sqrt(i_pivot / (mass * GRAVITY * com_distance + k))
