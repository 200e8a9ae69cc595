"""Records the squat of ``examples/walker_squat.csv``: dm_control's walker, driven in MuJoCo.

A PD controller (100 N*m/rad, 30 N*m*s/rad, ctrl = torque / gear clipped to the walker's
ctrlrange) bends both legs alike, hip s, knee -2 s, ankle s with s = 0.4 (1 - cos(2 pi t / 2)) / 2
rad, so the trunk stays upright and the feet flat; after 1 s standing (the soft contacts
settle) ``qpos`` is recorded at 100 Hz for 2 s. Run: ``python examples/walker_squat.py``.
"""

from pathlib import Path

import dm_control
import mujoco
import numpy as np

WALKER = Path(dm_control.__file__).resolve().parent / "suite" / "walker.xml"
OUT = Path(__file__).resolve().parent / "walker_squat.csv"


def main() -> None:
    m = mujoco.MjModel.from_xml_path(str(WALKER))
    d = mujoco.MjData(m)
    dofs = m.jnt_dofadr[m.actuator_trnid[:, 0]]
    gear = m.actuator_gear[:, 0]
    role = [m.actuator(a).name.split("_")[1] for a in range(m.nu)]  # hip, knee, ankle
    start, every = round(1.0 / m.opt.timestep), 4
    rows = []
    for i in range(start + round(2.0 / m.opt.timestep) + 1):
        if i >= start and (i - start) % every == 0:
            rows.append(d.qpos.copy())
        s = 0.4 * (1.0 - np.cos(np.pi * max(d.time - 1.0, 0.0))) / 2.0
        target = np.array([{"hip": s, "knee": -2.0 * s, "ankle": s}[r] for r in role])
        torque = 100.0 * (target - d.qpos[dofs]) - 30.0 * d.qvel[dofs]
        d.ctrl[:] = np.clip(torque / gear, -1.0, 1.0)
        mujoco.mj_step(m, d)
    names = [m.joint(j).name for j in range(m.njnt)]
    lines = [
        "# units: rad",
        "# dm_control's suite walker, a PD squat recorded from MuJoCo at 100 Hz"
        " (examples/walker_squat.py)",
        ",".join(["t", *names]),
    ]
    for k, q in enumerate(rows):
        lines.append(",".join(f"{v:.10g}" for v in (k * every * m.opt.timestep, *q)))
    OUT.write_text("\n".join(lines) + "\n")
    print(f"wrote {OUT}: {len(rows)} samples")


if __name__ == "__main__":
    main()
