"""``gaitsim bench --only replay,batch,validate``: the replay engine's figures, measured honestly.

* ``replay``: the stepping of `replay.replay` (one copy, with its recording, no files:
  `replay.sim.simulate`) against raw ``mj_step`` of the same model from the same initial state
  with the replay's own recorded ``ctrl`` (open loop: the same contacts and work), in the same
  process: ``replay_ratio`` = raw wall time / replay wall time for the same number of steps.
  The analysis after the run (derived arrays, the resets' least-work solves, every check) is
  timed apart (``replay_analysis_s``).
* ``batch``: `replay.batch.replay_batch` of 512 noisy copies against raw ``mujoco.batch``
  stepping of the same copies from the same initial states given what the replay gave them
  (``log_inputs``: the same steps of the same copies with their own torques, and the states
  the replay wrote at pushes and resets, open loop), on the machine's cores: ``batch_ratio`` =
  raw wall time / replay wall time. The inputs come from a logged run of their own; the timed
  replays keep no log (its copies cost 0-0.4 s of ~5 s). (It used to apply copy 0's torques
  to every copy without the resets: the copies then left the gait and fell through the floor
  into contact-free steps ~2-3 times cheaper than the replay's.)
* ``wbc``: the whole-body controllers' replay of a footed gait (the committed kaddar9
  active-arm optimum at 1.0 m/s, rebuilt from its optimisation variables, `_WBC_GAIT_X`)
  against raw open-loop ``mj_step`` as for ``replay``: ``wbc_soft_ratio`` under ``wbc-soft``
  (the default on flat feet) and ``wbc_ratio`` under the rigid-contact QP ``wbc``, 10 steps
  each.
* ``validate``: `gaitsim.app.pipelines.validate` of the demo gait for 10 steps with its
  ``.rrd`` and video (``validate_seconds``), and the frames per second of its video
  (``render_fps``: frames over the rendering and encoding time; validate starts the render
  processes before its replay, so their setup, 0.4-0.7 s on 2 cores, overlaps the replay and
  is counted in ``validate_seconds`` only); ``render_fps_cold``: the same video rendered by
  `replay.video.render_video` alone, its processes' setup included; ``validate_cli_seconds``:
  the same validation as a user runs it, ``gaitsim validate`` in a fresh interpreter (its
  start and imports included, ~2.5 s more on 2 cores).

Timings are medians over repeats; nothing here asserts a time.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import mujoco
import mujoco.batch
import numpy as np

from gaitsim.errors import GaitsimError

__all__ = ["SECTIONS", "run"]

SECTIONS = ("replay", "batch", "wbc", "validate")
_STATE = mujoco.mjtState.mjSTATE_INTEGRATION
#: the optimisation variables of the committed kaddar9 active-arm optimum at 1.0 m/s (8 starts;
#: ``results/kaddar9_cyclic_speed.csv.points/9e780e28d92adcca736c.json``)
_WBC_GAIT_X = (
    0.21002861216195828, -0.23763174222913827, -0.31708870968759084, -0.013903770215437457,
    -0.9281905746913254, -0.9280532570976606, 7.433079074179244, 6.702961675227902,
    -1.3602437943863535, 4.627242501741565, -2.4261868017991324, 3.971363476752219,
    3.9751521849226448, -0.6949024575921156, 0.262055857077393, 0.21205585707543353,
    0.07893697656189777, -0.9990753060411429, -0.9990546231138746, 13.24880094956755,
    2.3638472929076126, 0.5945320449174444, 0.2361286988732096, -3.893258707381235,
    -3.893089976177598, 0.49626148046182456, 0.13370498510010975,
)  # fmt: skip


def _demo_gait():
    from gaitsim import dynamics, models
    from gaitsim.gaits import aoustin

    mu = dynamics.floor_friction(models.load_model("aoustin7"))
    return aoustin.generate_ballistic(
        L=0.45, T=0.5, arm_amplitude=float(np.radians(36.8)), mu=mu, starts=16
    )


def _raw_open_loop(trajectory, ctrl: np.ndarray) -> float:
    """Wall time of ``mj_step`` from the replay's initial state under the recorded torques."""
    from replay import sim

    biped, _ = sim.load_bipeds(trajectory, None, None)
    m = biped.model
    d = mujoco.MjData(m)
    sim.initial_state(trajectory, biped, d, None)
    t0 = time.perf_counter()
    for u in ctrl:
        d.ctrl[:] = u
        mujoco.mj_step(m, d)
    return time.perf_counter() - t0


def replay_figures(trajectory, repeats: int) -> dict[str, Any]:
    """The single replay's stepping against raw open-loop stepping (see the module)."""
    import replay
    from replay import sim

    options = replay.ReplayOptions(steps=10)
    sim.simulate(trajectory, options)  # compiles the kernel (cached on disk after the first run)
    walls, raws = [], []
    run = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        run = sim.simulate(trajectory, options).run
        walls.append(time.perf_counter() - t0)
        raws.append(_raw_open_loop(trajectory, run.record.trimmed("ctrl")))
    t0 = time.perf_counter()
    res = replay.replay(trajectory, options=options)
    total = time.perf_counter() - t0
    step_s, raw_s = statistics.median(walls), statistics.median(raws)
    return {
        "replay_ratio": raw_s / step_s,
        "replay_stepping_s": step_s,
        "raw_open_loop_s": raw_s,
        "replay_samples": int(run.record.size),
        "replay_total_s": total,
        "replay_analysis_s": total - step_s,
        "replay_passed": bool(res.passed),
        "goal_replay_ratio": 0.5,
    }


def _wbc_gait():
    from gaitsim.gaits import cyclic

    problem = cyclic.problem_for("active", speed=1.0, k=0.0)
    return cyclic.optimize(problem, np.array(_WBC_GAIT_X), maxiter=0).trajectory(refine=10)


def wbc_figures(repeats: int) -> dict[str, Any]:
    """The whole-body controllers' stepping against raw open-loop stepping (see the module)."""
    import replay
    from replay import sim

    gait = _wbc_gait()
    out: dict[str, Any] = {}
    for key, controller, steps in (("wbc_soft", "wbc-soft", 10), ("wbc", "wbc", 10)):
        options = replay.ReplayOptions(steps=steps, controller=controller)
        sim.simulate(gait, replace(options, steps=1))  # compiles the kernels (cached on disk)
        walls, raws, run = [], [], None
        for _ in range(repeats):
            t0 = time.perf_counter()
            run = sim.simulate(gait, options).run
            walls.append(time.perf_counter() - t0)
            raws.append(_raw_open_loop(gait, run.record.trimmed("ctrl")))
        step_s, raw_s = statistics.median(walls), statistics.median(raws)
        out.update({
            f"{key}_ratio": raw_s / step_s,
            f"{key}_stepping_s": step_s,
            f"{key}_raw_open_loop_s": raw_s,
            f"{key}_samples": int(run.record.size),
            f"{key}_steps_completed": int(run.steps_completed),
        })  # fmt: skip
    out["goal_wbc_ratio"] = 0.2
    return out


def batch_figures(trajectory, repeats: int, copies: int = 512) -> dict[str, Any]:
    """512 noisy copies in `replay.batch` against raw batched stepping (see the module)."""
    from replay import sim
    from replay.batch import replay_batch
    from replay.perturb import Perturbation

    threads = os.cpu_count() or 1
    perts = [Perturbation(qpos_noise=0.005, qvel_noise=0.02, seed=i) for i in range(copies)]
    biped, _ = sim.load_bipeds(trajectory, None, None)
    m = biped.model
    states = np.empty((copies, mujoco.mj_stateSize(m, _STATE)))
    d = mujoco.MjData(m)
    for i, p in enumerate(perts):
        sim.initial_state(trajectory, biped, d, p)
        mujoco.mj_getState(m, d, states[i], _STATE)
    walls, raws = [], []
    # what the replay gave the copies (a run of its own: the log's copies are not the product's)
    logged = replay_batch(trajectory, perts, steps=2, record=[0], nthread=threads, log_inputs=True)
    steps = logged.sim_steps
    (log,) = logged.inputs  # one batch of 512
    for _ in range(repeats):
        out = replay_batch(trajectory, perts, steps=2, record=[0], nthread=threads)
        walls.append(out.wall_time)
        if out.sim_steps != steps:  # pragma: no cover - the replay is deterministic
            raise GaitsimError("the batch replay did not repeat its steps")
        raw = mujoco.batch.Batch(m, nsim=copies, nthread=threads, persistent=True)
        raw.state[:] = states
        bound = raw.bind("ctrl")
        t0 = time.perf_counter()
        for kind, ids, value in log:  # the same steps, torques and state writes, open loop
            if kind == "ctrl":
                bound[ids] = value
                raw.step(ids)
            else:
                raw.state[ids] = value
        raws.append(time.perf_counter() - t0)
    wall, raw_s = statistics.median(walls), statistics.median(raws)
    return {
        "batch_ratio": raw_s / wall,
        "batch_copies": copies,
        "batch_sim_steps": int(steps),
        "batch_wall_s": wall,
        "batch_raw_s": raw_s,
        "batch_threads": threads,
        "goal_batch_ratio": 0.6,
    }


def validate_figures(trajectory) -> dict[str, Any]:
    """`gaitsim validate` of the demo gait, 10 steps, with its recording and video."""
    import replay
    from gaitsim.app import pipelines
    from replay import video

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        done = pipelines.validate(
            trajectory, Path(tmp), options=replay.ReplayOptions(steps=10), rrd="run.rrd",
            video="run.mp4",
        )  # fmt: skip
        total = time.perf_counter() - t0
        t0 = time.perf_counter()
        video.render_video(done.result, Path(tmp) / "cold.mp4")
        cold_s = time.perf_counter() - t0
        cli_s = _validate_cli_seconds(trajectory, Path(tmp))
    video_s = done.seconds.get("video", 0.0)
    return {
        "validate_seconds": total,
        "validate_cli_seconds": cli_s,
        "validate_parts_s": dict(done.seconds),
        "validate_passed": bool(done.result.passed),
        "render_fps": done.frames / video_s if video_s else 0.0,
        "render_fps_cold": done.frames / cold_s,
        "render_frames": int(done.frames),
        "goal_validate_seconds": 5.0,
        "goal_render_fps": 60.0,
    }


def _validate_cli_seconds(trajectory, tmp: Path) -> float:
    """Wall time of ``gaitsim validate gait.npz --steps 10``, its ``.rrd`` and video included.

    In a fresh interpreter: what a user waits for, its start and imports included.
    """
    import subprocess
    import sys

    gait = trajectory.save(tmp / "cli_gait.npz")
    cmd = [sys.executable, "-m", "gaitsim", "validate", str(gait), "--steps", "10", "--out"]
    t0 = time.perf_counter()
    run = subprocess.run([*cmd, str(tmp / "cli")], capture_output=True, text=True, check=False)
    seconds = time.perf_counter() - t0
    if run.returncode != 0:  # pragma: no cover - the demo gait holds every check
        raise GaitsimError(f"gaitsim validate of the demo gait failed: {run.stderr.strip()}")
    return seconds


def parse_only(text: str) -> list[str]:
    """The sections named in ``--only`` (comma-separated), checked against `SECTIONS`."""
    names = [x.strip() for x in text.split(",") if x.strip()]
    bad = [x for x in names if x not in SECTIONS]
    if bad or not names:
        raise GaitsimError(f"--only must name sections of {list(SECTIONS)}, got {text!r}")
    return names


def run(only: Sequence[str], *, quick: bool = False, repeats: int = 3) -> dict[str, Any]:
    """The figures of the sections ``only`` as one flat JSON object, with the machine."""
    gait = _demo_gait()
    reps = 1 if quick else repeats
    out: dict[str, Any] = {
        "cpu_count": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0],
        "mujoco": mujoco.__version__,
    }
    if "replay" in only:
        out.update(replay_figures(gait.trajectory, reps))
    if "batch" in only:
        out.update(batch_figures(gait.trajectory, reps))
    if "wbc" in only:
        out.update(wbc_figures(reps))
    if "validate" in only:
        out.update(validate_figures(gait.trajectory))
    return out
