"""Pipelines of the application: validate a gait, run the demo, physics verdicts for sweeps.

Each pipeline is one library function that the CLI calls after parsing its arguments; it returns
a typed result and writes its artefacts (``report.json``, ``run.rrd``, ``run.mp4``) atomically.
This is the layer that knows the generators and the replay together.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import time
from pathlib import Path
from typing import IO, Any

import numpy as np

from gaitsim import jsonio
from gaitsim.app.output_set import MANIFEST
from gaitsim.errors import GaitsimError
from gaitsim.trajectory import GaitTrajectory

__all__ = [
    "MANIFEST",
    "ValidationRun",
    "check_validate_outputs",
    "CHECK_LEGEND",
    "check_table",
    "reset_note",
    "demo",
    "replay_verdict",
    "roussel_verdict",
    "validate",
]

DEMO = {"L": 0.45, "T": 0.5, "arm_amplitude_deg": 36.8, "starts": 16, "steps": 10}


@dataclasses.dataclass(frozen=True)
class ValidationRun:
    """What `validate` did.

    Attributes:
        result: the `replay.ReplayResult`.
        report: the JSON report written to ``report_path``.
        report_path: ``OUT/report.json``.
        rrd: the Rerun recording written, or None.
        video: the video written, or None.
        frames: frames of the video (0 without one).
        seconds: wall time of each part, s (``replay``, ``push_margin``, ``rrd``, ``video``).
        push_margin: the `replay.push_margin.PushMargin` measured, or None.
    """

    result: Any
    report: dict
    report_path: Path
    rrd: Path | None
    video: Path | None
    frames: int
    seconds: dict
    push_margin: Any = None

    @property
    def verdict(self) -> Any:
        """The `replay.verdict.Verdict` (its JSON is the report's ``verdict``)."""
        return self.result.verdict(self.push_margin)

    @property
    def passed(self) -> bool:
        """Every check holds and the run did not fall."""
        return bool(self.result.passed)

    @property
    def exit_code(self) -> int:
        """0 when every check holds, 1 when one fails (the CLI's convention)."""
        return 0 if self.passed else 1


def _say(log: IO[str] | None, text: str) -> None:
    if log is not None:
        print(text, file=log)


def check_validate_outputs(
    out_dir: str | os.PathLike[str],
    *,
    rrd: str | os.PathLike[str] | None = "run.rrd",
    video: str | os.PathLike[str] | None = "run.mp4",
) -> None:
    """Refuses outputs of `validate` that cannot be written or collide (`outputs.OutputError`)."""
    from gaitsim.app import outputs

    out_dir = Path(out_dir)
    files: dict[str, Any] = {"--out (its report.json)": out_dir / "report.json"}
    files["--out (its manifest.json)"] = out_dir / MANIFEST
    if rrd is not None:
        files["--rrd"] = out_dir / rrd
    if video is not None:
        files["--video"] = out_dir / video
    outputs.check_outputs(files, folders={"--out": out_dir})


def validate(
    trajectory: GaitTrajectory,
    out_dir: str | os.PathLike[str],
    *,
    options: Any = None,
    rrd: str | os.PathLike[str] | None = "run.rrd",
    video: str | os.PathLike[str] | None = "run.mp4",
    slowmo: float = 1.0,
    log: IO[str] | None = None,
    extra: dict[str, Any] | None = None,
    push_margin: bool = False,
) -> ValidationRun:
    """Replays a gait, checks it, and writes the report, the recording and the video as one set.

    The outputs are checked before the replay (`check_validate_outputs`). The files inside
    ``out_dir`` are written into a hidden staging folder there and moved into place together
    once all are written, with ``manifest.json`` (the run id and the set's files) written last;
    the files of the previous set that this run does not rewrite are removed first. A run
    killed at any point leaves files of one run only (`output_set`); staging folders of killed
    runs are removed by the next run.

    Args:
        trajectory: the reference gait.
        out_dir: folder of ``report.json`` (created if missing).
        options: `replay.ReplayOptions` (default: its defaults).
        rrd: the Rerun recording; a relative path is taken inside ``out_dir``; None: none.
        video: the video; relative paths as for ``rrd``; None: none.
        slowmo: the video plays this many times slower than real time (`gaitsim.limits`).
        log: stream for progress lines, or None.
        extra: more files of the set, name inside ``out_dir`` -> writer(path) (the demo's gait).
        push_margin: also measure the largest trunk push the gait survives
            (`replay.push_margin.push_margin`, batched replays under the same options) into
            the report's ``verdict.push_margin_Ns``.

    Returns:
        The `ValidationRun`.
    """
    import replay
    from gaitsim import limits

    limits.check("slowmo", slowmo, field="slowmo")
    options = options or replay.ReplayOptions()
    limits.check("steps", options.steps, field="steps")
    if push_margin and options.reset != "ideal":  # refused before the replay, not after
        raise GaitsimError(
            "--push-margin runs batched replays, which reset 'ideal' only: drop --reset pulse"
        )
    check_validate_outputs(out_dir, rrd=rrd, video=video)
    out_dir = Path(out_dir)
    rrd_path = None if rrd is None else out_dir / rrd
    mp4_path = None if video is None else out_dir / video
    with contextlib.ExitStack() as stack:
        # the video's render processes set up their OpenGL while the replay runs (a core each)
        warm = None if mp4_path is None else _renderers(trajectory)
        if warm is not None:
            stack.enter_context(warm)
        return _validate(
            trajectory, options, result_paths=(out_dir, rrd_path, mp4_path), slowmo=slowmo,
            log=log, extra=extra, push_margin=push_margin, renderers=warm,
        )  # fmt: skip


def _renderers(trajectory: GaitTrajectory) -> Any:
    """The video's render processes, started now; None where they cannot be.

    The video then starts its own, and reports why they fail.
    """
    from replay import video

    try:
        return video.start_renderers(trajectory.model, trajectory.variant)
    except (ImportError, OSError, RuntimeError, ValueError):
        return None


def _validate(
    trajectory: GaitTrajectory,
    options: Any,
    *,
    result_paths: tuple[Path, Path | None, Path | None],
    slowmo: float,
    log: IO[str] | None,
    extra: dict[str, Any] | None,
    push_margin: bool,
    renderers: Any,
) -> ValidationRun:
    import replay
    from gaitsim.app import output_set, progress

    out_dir, rrd_path, mp4_path = result_paths
    t0 = time.perf_counter()
    with progress.working(f"replaying {options.steps} steps in MuJoCo"):
        result = replay.replay(trajectory, options=options)
    seconds = {"replay": time.perf_counter() - t0}
    margin = None
    if push_margin:
        from replay.push_margin import push_margin as measure

        with progress.working("measuring the push margin (batched pushed replays)"):
            survived = not result.fell and result.steps_completed == options.steps
            margin = measure(trajectory, options, unpushed=survived)
        seconds["push_margin"] = margin.wall_time
    report = result.report(margin)
    report["wall_time"] = None  # kept out so identical inputs give identical files
    frames = 0
    with output_set.OutputSet(out_dir) as outset:
        report_path = out_dir / "report.json"
        jsonio.write_json(outset.path(report_path), report)
        for name, writer in (extra or {}).items():
            writer(outset.path(out_dir / name))
        if rrd_path is not None:
            from replay import rerun_log

            t0 = time.perf_counter()
            with progress.working("writing the Rerun recording"):
                rerun_log.write_rrd(result, outset.path(rrd_path), reference=trajectory)
            seconds["rrd"] = time.perf_counter() - t0
        if mp4_path is not None and result.t.size == 0:
            _say(log, f"no video: the replay recorded no sample ({result.failure})")
            mp4_path = None
        elif mp4_path is not None:
            frames, seconds["video"] = _render(
                result, outset.path(mp4_path), slowmo, rrd_path, renderers
            )
    return ValidationRun(result, report, report_path, rrd_path, mp4_path, frames, seconds, margin)


def _render(
    result: Any, path: Path, slowmo: float, rrd: Path | None, renderers: Any = None
) -> tuple[int, float]:
    from mujoco import FatalError

    from gaitsim.app import progress
    from replay import video

    t0 = time.perf_counter()
    try:
        with progress.working("rendering the video"):
            video.render_video(result, path, slowmo=slowmo, renderers=renderers)
    except (FatalError, ImportError, OSError, RuntimeError) as exc:  # no OpenGL, no ffmpeg
        where = f"; {rrd} is written" if rrd is not None else ""
        raise GaitsimError(
            f"video {path} not written: {exc}".replace("\n", " ")
            + f"{where}; try MUJOCO_GL=egl or --no-video"
        ) from exc
    return len(video.frame_samples(result, slowmo=slowmo)), time.perf_counter() - t0


CHECK_LEGEND = (
    "worst: the check's quantity at its worst sample (in the check's unit, e.g. N, m, rad, or"
    " the mu a friction check requires); margin: how far that sample is from failing (>= -tol"
    " passes; negative = violated); tol: the tolerance the margin is allowed below 0;"
    " '-': not applicable (an unloaded contact needs no friction)"
)


def _unloaded(c: Any) -> bool:
    return "requires mu >= inf" in c.detail or (
        "requires mu" in c.detail and not np.isfinite(c.worst)
    )


def check_table(result: Any) -> str:
    """The check table of a replay as fixed-width text, one row per check, with its legend.

    A friction check of a contact that carries no load at some sample has no finite mu bound:
    its worst is printed ``-`` and its detail says ``unloaded``.
    """
    lines = [
        f"{'source':<10} {'check':<22} {'step':>4} {'ok':<4} {'worst':>12} {'margin':>12}"
        f" {'tol':>8} {'at s':>7}  detail"
    ]
    for c in result.checks:
        at = f"{c.time:.3f}" if c.time is not None else "-"
        step = "-" if c.step is None else str(c.step)
        detail = c.detail
        if _unloaded(c):
            contact = c.detail.split(" requires")[0].strip()
            detail = f"{contact} unloaded at some sample (F_n <= 0): no mu bound".strip()
        worst = f"{c.worst:>12.5g}" if np.isfinite(c.worst) else f"{'-':>12}"
        margin = f"{c.margin:>12.5g}" if np.isfinite(c.margin) else f"{'-':>12}"
        lines.append(
            f"{c.source:<10} {c.name:<22} {step:>4} {'yes' if c.passed else 'NO':<4}"
            f" {worst} {margin} {c.tolerance:>8.2g} {at:>7}  {detail}"
        )
    lines.append(CHECK_LEGEND)
    return "\n".join(lines)


def reset_note(result: Any, trajectory: GaitTrajectory | None = None) -> str | None:
    """Why the resets' W differs from the gait's W, with both numbers; None without resets."""
    ws = [float(r.W) for r in getattr(result, "resets", []) if np.isfinite(getattr(r, "W", np.nan))]
    ws = [w for w in ws if w > 0]
    if not ws:
        return None
    gait_w = None
    if trajectory is not None:
        gait_w = trajectory.provenance.costs.get("W")
    ref = f"the gait's W = {gait_w:.4g} J is" if gait_w is not None else "the gait's W is"
    return (
        f"resets: W = {min(ws):.4g} .. {max(ws):.4g} J over {len(ws)} resets, each the least"
        f" work at the actual pre-reset state of the simulation; {ref} the least work at the"
        " reference pre-reset state, so they differ by how far the simulated state has drifted"
    )


def demo(
    out_dir: str | os.PathLike[str] = "runs/demo", *, log: IO[str] | None = None
) -> ValidationRun:
    """``gaitsim demo``: the optimal ballistic gait of aoustin7 at the floor's friction, replayed.

    Generates the gait of Aoustin & Formal'skii (winter set, L = 0.45 m, T = 0.5 s, arm
    amplitude 36.8 deg, impulsive reactions inside the floor's friction cone), writes
    ``OUT/gait.npz`` and validates it for 10 steps into ``OUT`` (report, recording, video).
    """
    import replay
    from gaitsim import dynamics, models
    from gaitsim.gaits import aoustin

    out_dir = Path(out_dir)
    mu = dynamics.floor_friction(models.load_model("aoustin7"))
    _say(
        log,
        f"gaitsim demo: the ballistic gait of aoustin7 (winter set) at L = {DEMO['L']} m,"
        f" T = {DEMO['T']} s, a = {DEMO['arm_amplitude_deg']} deg, impulsive reactions within"
        f" the floor's mu = {mu:g}",
    )
    from gaitsim.app import progress

    check_validate_outputs(out_dir)
    with progress.working("generating the ballistic gait"):
        gait = aoustin.generate_ballistic(
            L=DEMO["L"],
            T=DEMO["T"],
            arm_amplitude=float(np.radians(DEMO["arm_amplitude_deg"])),
            mu=mu,
            starts=DEMO["starts"],
        )
    _say(
        log,
        f"generated in {gait.report['wall_time']:.1f} s: W = {gait.double_support.W:.3f} J,"
        f" BVP residual {gait.single_support.residual:.1e} rad; replaying {DEMO['steps']}"
        " steps in MuJoCo",
    )
    return validate(
        gait.trajectory,
        out_dir,
        options=replay.ReplayOptions(steps=DEMO["steps"]),
        extra={"gait.npz": gait.trajectory.save},
    )


def replay_verdict(
    trajectory: GaitTrajectory,
    steps: int,
    *,
    controller: str = "computed-torque",
    prefix: str = "replay",
    clock: str = "auto",
) -> dict[str, Any]:
    """Physics verdict of ``replay(trajectory, steps=steps)`` as sweep-row fields.

    Returns ``{PREFIX_passed, PREFIX_steps_completed, PREFIX_failure, PREFIX_cause,
    PREFIX_first_failing}`` (None, None, "", "", "" when ``steps`` is 0): the cause is the class
    of `replay.verdict.CAUSES` ("" when the replay passed; ``reference`` when the gait itself
    is inconsistent; ``other`` when the replay refused the trajectory), the first failing
    quantity as one line.
    """
    if steps <= 0:
        return {
            f"{prefix}_passed": None,
            f"{prefix}_steps_completed": None,
            f"{prefix}_failure": "",
            f"{prefix}_cause": "",
            f"{prefix}_first_failing": "",
        }
    from replay.sim import replay

    try:
        res = replay(trajectory, steps=steps, controller=controller, clock=clock)
    except GaitsimError as exc:  # a trajectory the replay refuses is a verdict, not a crash
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        return {
            f"{prefix}_passed": False,
            f"{prefix}_steps_completed": 0,
            f"{prefix}_failure": first[:160],
            f"{prefix}_cause": "other",
            f"{prefix}_first_failing": "",
        }
    return verdict_fields(res, prefix)


def verdict_fields(res: Any, prefix: str) -> dict[str, Any]:
    """The `replay_verdict` fields of a finished `replay.ReplayResult`."""
    failure = res.failure
    if not res.passed and not failure:
        names = dict.fromkeys(f"{c.source}:{c.name}" for c in res.failed_checks())
        failure = "failed " + ",".join(names)
    cause = res.verdict().cause
    return {
        f"{prefix}_passed": bool(res.passed),
        f"{prefix}_steps_completed": int(res.steps_completed),
        f"{prefix}_failure": failure[:160],
        f"{prefix}_cause": "" if cause is None else cause.kind,
        f"{prefix}_first_failing": "" if cause is None else cause.first.text()[:160],
    }


#: the controllers a roussel4 step is replayed under, by the prefix of their verdict fields
ROUSSEL_CONTROLLERS = {
    "replay": "computed-torque",
    "replay_ff": "feedforward",
    "replay_wbc": "wbc",
    "replay_wbcs": "wbc-soft",
}


def roussel_verdict(trajectory: GaitTrajectory) -> dict[str, Any]:
    """Replays one roussel4 step in MuJoCo (computed torque, ``steps=1``, ``clock="time"``).

    Returns:
        ``{"passed", "failed" (check names), "failure", "tracking_max_rad", "J_replay",
        "controllers"}``, with ``J_replay`` the paper's cost of the torques the simulation
        applied, N^2 m^2 s, and ``controllers`` the `replay_verdict` fields of the step under
        each controller of `ROUSSEL_CONTROLLERS` (cause "" when it holds every check).
    """
    from gaitsim.gaits import roussel
    from replay.sim import replay

    res = replay(trajectory, steps=1, clock="time", controller="computed-torque")
    rep = res.report()
    return {
        "passed": bool(res.passed),
        "failed": rep["failed"],
        "failure": res.failure,
        "tracking_max_rad": rep["tracking"]["max_rad"],
        "J_replay": roussel.paper_cost(res.t, res.ctrl) if res.t.size > 1 else float("nan"),
        "controllers": {
            prefix: verdict_fields(res, prefix)
            if name == "computed-torque"  # the replay above
            else replay_verdict(trajectory, 1, controller=name, prefix=prefix, clock="time")
            for prefix, name in ROUSSEL_CONTROLLERS.items()
        },
    }
