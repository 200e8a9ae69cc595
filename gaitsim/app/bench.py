"""``gaitsim bench``: every benchmark as a ratio measured in the same run on this machine.

* replay stepping (with its recording) / raw open-loop `mujoco.mj_step` of the same model from
  the same initial state with the replay's own recorded ctrl (`gaitsim.app.bench_replay`);
* simulated seconds per wall second of the replay;
* wall time of one ballistic (L, T, a) solve, cold and warm-started, and of a small W(a) sweep
  on the machine's cores (the paper gives no CPU time for it);
* batched robustness (`replay.robustness`, copies stepped in `mujoco.batch` under the vectorised
  computed torque) sim-steps/s over raw `mujoco.batch` stepping of the same model, both on the
  machine's cores, the raw figure measured before and after each robustness run;
* wall time of one kaddar9 cyclic optimum at V = 1 m/s (goal 20 s) and of a speed sweep
  warm-started from the neighbouring speed against cold starts (the paper gives no CPU time).

Timings are medians over repeats; nothing here asserts a time.
"""

from __future__ import annotations

import os
import platform
import statistics
import time
from pathlib import Path
from typing import Any

import mujoco
import mujoco.batch
import numpy as np

from gaitsim import models

__all__ = ["run"]


def _raw_batch_steps_per_second(
    model: mujoco.MjModel, qpos: np.ndarray, threads: int, *, nsim: int = 256, calls: int = 200
) -> float:
    """Sim-steps/s of a plain `mujoco.batch.Batch` of ``nsim`` copies (no controller)."""
    batch = mujoco.batch.Batch(model, nsim=nsim, nthread=threads)
    batch.bind("qpos")[:] = qpos
    batch.step()
    t0 = time.perf_counter()
    for _ in range(calls):
        batch.step()
    return nsim * calls / (time.perf_counter() - t0)


def run(*, quick: bool = False, repeats: int = 3) -> dict[str, Any]:
    """Runs the benchmarks and returns the report (JSON data).

    Size: one benchmark after the other in one process, so that every ratio shares the
    same machine state; each section is a few lines of timing.
    """
    import replay
    from gaitsim.gaits import aoustin, arm_swing, ballistic

    biped = models.load_model("aoustin7")
    out: dict[str, Any] = {
        "machine": {
            "cpu_count": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
            "mujoco": mujoco.__version__,
        },
        "quick": quick,
    }
    # generator
    cold, warm = [], []
    step = None
    for _ in range(1 if quick else repeats):
        t0 = time.perf_counter()
        step = ballistic.solve_ballistic(biped, L=0.45, T=0.5, arm_amplitude=np.radians(36.8))
        cold.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        ballistic.solve_ballistic(
            biped, L=0.45, T=0.5, arm_amplitude=np.radians(38.8), warm_start=step
        )
        warm.append(time.perf_counter() - t0)
    gait = aoustin.generate_ballistic(starts=16)
    out["generator"] = {
        "ballistic_bvp_cold_s": statistics.median(cold),
        "ballistic_bvp_warm_s": statistics.median(warm),
        "ballistic_step_with_double_support_s": gait.report["wall_time"],
        "paper_cpu_time_s": None,
        "goal_s_per_point": 1.0,
    }
    amps = [30.0, 34.0, 38.0, 42.0] if quick else list(np.arange(0.0, 61.0, 4.0))
    t0 = time.perf_counter()
    arm_swing.sweep(
        params_sets=["winter"], Ls=[0.45], Ts=[0.45, 0.5, 0.55], amplitudes_deg=amps, progress=False
    )
    sweep_s = time.perf_counter() - t0
    out["sweep"] = {
        "points": 3 * len(amps),
        "workers": os.cpu_count(),
        "wall_s": sweep_s,
        "s_per_point": sweep_s / (3 * len(amps)),
        "fig4_points_0_60_2": 93,
        "fig4_extrapolated_s": sweep_s / (3 * len(amps)) * 93,
        "goal_fig4_s": 60.0,
    }
    # replay stepping versus raw open-loop mj_step with its own recorded ctrl (bench_replay)
    from gaitsim.app import bench_replay

    fig = bench_replay.replay_figures(gait.trajectory, 1 if quick else repeats)
    res = replay.replay(gait.trajectory, steps=2 if quick else 4)
    n_sim = fig["replay_samples"]
    out["replay"] = {
        "sim_steps": int(n_sim),
        "replay_steps_per_s": n_sim / fig["replay_stepping_s"],
        "raw_mj_step_steps_per_s": n_sim / fig["raw_open_loop_s"],
        "ratio_replay_over_raw": fig["replay_ratio"],
        "goal_ratio_without_recording": 0.5,
        "sim_seconds_per_wall_second": n_sim / fig["replay_stepping_s"] * biped.model.opt.timestep,
        "replay_total_s": fig["replay_total_s"],
        "resets": len(res.resets),
    }
    # sweep speed-up over serial on this machine's cores (a cheap real generator)
    import tempfile

    from gaitsim.app import sweep

    chains = [[{"k": float(k)}] for k in range(4 if quick else 8)]
    speed: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for executor in ("serial", "local"):
            t0 = time.perf_counter()
            sweep.run_sweep(
                "arm_period",
                chains,
                out=Path(tmp) / f"{executor}.csv",
                executor=executor,
                progress=False,
            )
            speed[executor] = time.perf_counter() - t0
    cores = os.cpu_count() or 1
    out["sweep_executor"] = {
        "points": len(chains),
        "serial_s": speed["serial"],
        "local_s": speed["local"],
        "speedup": speed["serial"] / speed["local"],
        "cores": cores,
        "goal_speedup": 0.8 * cores,
    }
    # robustness copies in one mujoco.batch run versus raw batched stepping of the same model
    from replay import robustness

    pushes = [0.0, 10.0, 20.0, 30.0]
    per_size = 32 if quick else 128  # 128 or 512 copies: one batch (`replay_batch`'s chunk)
    threads = os.cpu_count() or 1
    copies, qpos0 = len(pushes) * per_size, gait.trajectory.qpos[0]
    rob_runs, raw_runs = [], []
    for _ in range(1 if quick else repeats):
        raw_runs.append(_raw_batch_steps_per_second(biped.model, qpos0, threads, nsim=copies))
        rob = robustness.robustness(
            gait.trajectory,
            steps=2,
            pushes=pushes,
            n=per_size,
            qpos_noise=0.005,
            qvel_noise=0.02,
            workers=threads,
        )
        rob_runs.append(rob)
        raw_runs.append(_raw_batch_steps_per_second(biped.model, qpos0, threads, nsim=copies))
    rob = sorted(rob_runs, key=lambda r: r["sim_steps_per_s"])[len(rob_runs) // 2]
    raw_batch = statistics.median(raw_runs)
    out["robustness"] = {
        "copies": rob["copies"],
        "steps": rob["steps"],
        "sim_steps": rob["sim_steps"],
        "wall_s": rob["wall_time"],
        "threads": rob["workers"],
        "sim_steps_per_s": rob["sim_steps_per_s"],
        "raw_batched_steps_per_s": raw_batch,
        "ratio": rob["sim_steps_per_s"] / raw_batch,
        "goal_ratio": 0.6,
    }
    # kaddar9 cyclic gait: one optimum at V = 1 m/s, and a speed sweep warm-started along speed
    out["cyclic"] = _cyclic_bench(quick)
    from gaitsim.app import bench_ballistic, bench_cyclic

    out["ballistic"] = bench_ballistic.run(quick=quick, repeats=repeats)
    out["cyclic_optimum"] = bench_cyclic.cyclic_optimum()
    # rendering and Rerun logging of the replay above
    from replay import rerun_log, video

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        rerun_log.write_rrd(res, Path(tmp) / "run.rrd")
        rrd_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        n_frames = sum(1 for _ in video.render_frames(res, fps=30))
        render_s = time.perf_counter() - t0
    out["outputs"] = {
        "rerun_log_s": rrd_s,
        "rerun_log_s_per_sim_s": rrd_s / float(res.t[-1]),
        "render_frames": n_frames,
        "render_fps": n_frames / render_s if render_s else 0.0,
    }
    return out


def _cyclic_bench(quick: bool) -> dict[str, Any]:
    """Wall times of the kaddar9 optimiser (one process, SLSQP with exact gradients)."""
    from gaitsim.gaits import cyclic

    t0 = time.perf_counter()
    first = cyclic.optimize(cyclic.problem_for("active", speed=1.0))
    one = time.perf_counter() - t0
    speeds = [1.1] if quick else [1.1, 1.2, 1.3]
    warm_s, cold_s, x = [], [], first.x
    for v in speeds:
        problem = cyclic.problem_for("active", speed=v)
        t0 = time.perf_counter()
        gait = cyclic.optimize(problem, x)
        warm_s.append(time.perf_counter() - t0)
        x = gait.x if gait.feasible else x
        t0 = time.perf_counter()
        cyclic.optimize(problem)
        cold_s.append(time.perf_counter() - t0)
    return {
        "one_optimum_V1_s": one,
        "one_optimum_feasible": bool(first.feasible),
        "iterations": first.solver["iterations"],
        "evaluations": first.solver["evaluations"],
        "gradients": first.solver["gradients"],
        "goal_s": 20.0,
        "paper_cpu_time_s": None,
        "sweep_speeds": speeds,
        "sweep_warm_s_per_point": statistics.mean(warm_s),
        "sweep_cold_s_per_point": statistics.mean(cold_s),
    }


def format_table(report: dict[str, Any]) -> str:
    """Returns the report as a text table."""
    g, s, r = report["generator"], report["sweep"], report["replay"]
    sweep_label = f"W(a) sweep, {s['points']} points, s per point"
    lines = [
        f"machine: {report['machine']['cpu_count']} cores, {report['machine']['platform']},"
        f" mujoco {report['machine']['mujoco']}",
        f"{'benchmark':<48} {'measured':>12} {'goal':>10}",
        f"{'ballistic BVP, cold (s)':<48} {g['ballistic_bvp_cold_s']:>12.3f}"
        f" {g['goal_s_per_point']:>10.1f}",
        f"{'ballistic BVP, warm-started (s)':<48} {g['ballistic_bvp_warm_s']:>12.3f}"
        f" {g['goal_s_per_point']:>10.1f}",
        f"{'ballistic step + optimal double support (s)':<48}"
        f" {g['ballistic_step_with_double_support_s']:>12.3f} {'':>10}",
        f"{'paper CPU time (s)':<48} {'not given':>12} {'':>10}",
        f"{sweep_label:<48} {s['s_per_point']:>12.3f} {'':>10}",
        f"{'Fig. 4 sweep (93 points) extrapolated (s)':<48} {s['fig4_extrapolated_s']:>12.1f}"
        f" {s['goal_fig4_s']:>10.0f}",
        f"{'replay steps/s':<48} {r['replay_steps_per_s']:>12.0f} {'':>10}",
        f"{'raw mj_step steps/s':<48} {r['raw_mj_step_steps_per_s']:>12.0f} {'':>10}",
        f"{'replay / raw mj_step':<48} {r['ratio_replay_over_raw']:>12.4f}"
        f" {r['goal_ratio_without_recording']:>10.2f}",
        f"{'simulated s per wall s':<48} {r['sim_seconds_per_wall_second']:>12.3f} {'':>10}",
    ]
    e, rb, o = report["sweep_executor"], report["robustness"], report["outputs"]
    lines += [
        f"{'sweep speed-up, local / serial':<48} {e['speedup']:>12.2f} {e['goal_speedup']:>10.2f}",
        f"{'batched robustness / raw batched stepping':<48} {rb['ratio']:>12.4f}"
        f" {rb['goal_ratio']:>10.2f}",
        f"{'Rerun logging, s per simulated s':<48} {o['rerun_log_s_per_sim_s']:>12.4f} {'':>10}",
        f"{'render fps, 640x480':<48} {o['render_fps']:>12.1f} {'':>10}",
    ]
    c = report.get("cyclic")
    if c:
        lines += [
            f"{'kaddar9 optimum, active arms, V = 1 m/s (s)':<48} {c['one_optimum_V1_s']:>12.1f}"
            f" {c['goal_s']:>10.0f}",
            f"{'kaddar9 speed sweep, warm-started (s/point)':<48}"
            f" {c['sweep_warm_s_per_point']:>12.1f} {'':>10}",
            f"{'kaddar9 speed sweep, cold (s/point)':<48}"
            f" {c['sweep_cold_s_per_point']:>12.1f} {'':>10}",
            f"{'Kaddar et al. CPU time (s)':<48} {'not given':>12} {'':>10}",
        ]
    if report.get("ballistic"):
        from gaitsim.app import bench_ballistic

        lines += bench_ballistic.format_lines(report["ballistic"])
    return "\n".join(lines)
