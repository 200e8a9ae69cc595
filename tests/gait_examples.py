"""Small valid trajectories shared by the trajectory, importer and bad-file tests.

Each motion is a sum of sines about the model's ``home`` pose with analytic velocities and
accelerations, so importers that differentiate numerically can be checked against exact values.
"""

import numpy as np

from gaitsim import models
from gaitsim.trajectory import Cyclic, Event, GaitTrajectory, Phase, Provenance


def smooth_motion(biped: models.Biped, t: np.ndarray, *, seed: int = 0):
    """Returns qpos, qvel, qacc (N, nq): home pose + sines, rootx advancing at 0.9 m/s."""
    rng = np.random.default_rng(seed)
    q0 = biped.model.key("home").qpos.copy()
    amp = rng.uniform(0.05, 0.2, size=biped.nq)
    omega = 2 * np.pi / rng.uniform(0.8, 1.6, size=biped.nq)  # rad/s
    phi = rng.uniform(0, 2 * np.pi, size=biped.nq)
    arg = np.outer(t, omega) + phi
    qpos = q0 + amp * np.sin(arg)
    qvel = amp * omega * np.cos(arg)
    qacc = -amp * omega**2 * np.sin(arg)
    x = biped.joint_index("rootx")
    qpos[:, x] = 0.9 * t
    qvel[:, x] = 0.9
    qacc[:, x] = 0.0
    return qpos, qvel, qacc


def aoustin7_gait(n: int = 51) -> GaitTrajectory:
    """0.5 s of single support on the left tip, ended by an impulsive reset."""
    biped = models.load_model("aoustin7", params_set="winter")
    t = np.linspace(0.0, 0.5, n)
    qpos, qvel, qacc = smooth_motion(biped, t, seed=7)
    ctrl = 10.0 * np.sin(np.outer(t, np.arange(1, biped.nu + 1)))
    force = np.column_stack([5.0 * np.cos(4 * t), 400.0 + 50.0 * np.sin(6 * t)])
    reset = Event(
        kind="impulsive_reset",
        t=0.5,
        contacts=("right_tip", "left_tip"),
        data={
            "qvel_minus": qvel[-1],
            "qvel_plus": 0.5 * qvel[-1],
            "I_minus": np.linspace(-2.0, 2.0, biped.nu),
            "I_plus": np.linspace(1.0, -1.0, biped.nu),
            "impulse_right_tip": np.array([12.5, 80.0]),
            "impulse_left_tip": np.array([-1.5, 3.0]),
        },
    )
    return GaitTrajectory.from_biped(
        biped,
        t=t,
        qpos=qpos,
        qvel=qvel,
        qacc=qacc,
        ctrl=ctrl,
        phases=(Phase(0.0, 0.5, "single_support", ("left_tip",)),),
        events=(reset,),
        contact_forces={"left_tip": force},
        cyclic=Cyclic(mirror=True, advance_x=0.45),
        provenance=Provenance(
            generator="tests.gait_examples",
            parameters={"L": 0.45, "T": 0.5, "arm_amplitude_deg": 36.8, "options": ["mu"]},
            costs={"W": 152.25, "C_Gamma": 0.0},
            solver={"status": "converged", "iterations": 12, "margins": {"unilateral": 0.1}},
        ),
    )


def kaddar9_gait(n: int = 61) -> GaitTrajectory:
    """Double support on left heel and right toe, then flat-foot single support on the left."""
    biped = models.load_model("kaddar9", arms="passive", k=4.8)
    t = np.linspace(0.0, 0.6, n)
    qpos, qvel, qacc = smooth_motion(biped, t, seed=9)
    ctrl = np.cos(np.outer(t, np.arange(1, biped.nu + 1)))
    return GaitTrajectory.from_biped(
        biped,
        t=t,
        qpos=qpos,
        qvel=qvel,
        qacc=qacc,
        ctrl=ctrl,
        phases=(
            Phase(0.0, 0.15, "double_support", ("left_heel", "right_toe")),
            Phase(0.15, 0.6, "single_support", ("left_heel", "left_toe")),
        ),
        events=(
            Event(kind="takeoff", t=0.15, contacts=("right_toe",)),
            Event(
                kind="impact",
                t=0.6,
                contacts=("right_heel",),
                data={"qvel_minus": qvel[-1], "qvel_plus": 0.8 * qvel[-1]},
            ),
        ),
        contact_forces={
            "left_heel": np.column_stack([np.zeros(n), 300.0 + 10 * t]),
            "left_toe": np.column_stack([np.ones(n), 100.0 + 10 * t]),
        },
        cyclic=Cyclic(advance_x=0.5),
        provenance=Provenance(generator="tests.gait_examples", costs={"J": 3.5}),
    )


def minimal_gait(name: str = "roussel4", n: int = 5) -> GaitTrajectory:
    """The fewest fields: no events, forces, cyclic relabelling or costs."""
    biped = models.load_model(name)
    t = np.linspace(0.0, 0.4, n)
    qpos, qvel, qacc = smooth_motion(biped, t, seed=1)
    side = biped.contact_sites["left"]
    return GaitTrajectory.from_biped(
        biped,
        t=t,
        qpos=qpos,
        qvel=qvel,
        qacc=qacc,
        phases=[Phase(0.0, 0.4, "single_support", side)],
    )
