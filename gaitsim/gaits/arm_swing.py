"""W versus arm amplitude (Aoustin & Formal'skii, sec. V, Figs. 4-5) as a parallel sweep.

Each curve (parameter set, L, T) is solved along increasing amplitudes with continuation: the
ballistic solution at one amplitude warm-starts the next. Curves run in parallel on local
processes; each finished curve is merged into the CSV, which is rewritten atomically.
"""

from __future__ import annotations

import concurrent.futures
import csv
import io
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gaitsim import models
from gaitsim.atomic import atomic_path
from gaitsim.errors import GaitsimError
from gaitsim.gaits import ballistic, impulsive

__all__ = ["COLUMNS", "optimal_amplitude", "run_curve", "sweep", "write_csv_atomic"]

COLUMNS = (
    "params_set",
    "L",
    "T",
    "arm_amplitude_deg",
    "status",
    "W",
    "admissible",
    "min_normal_force",
    "min_clearance",
    "com_excursion",
    "max_friction_ratio",
    "impulse_friction_ratio",
    "endpoint_residual",
    "residual_eqs_4_7",
    "starts_at_best",
    "starts",
    "wall_time",
    "error",
)


def run_curve(
    params_set: str,
    L: float,
    T: float,
    amplitudes_deg: Sequence[float],
    *,
    branch: str = "knee-forward",
    mu: float | None = None,
    approach: bool = False,
    starts: int = 16,
) -> list[dict[str, Any]]:
    """Solves one W(a) curve with continuation.

    A failed point records its error and the curve goes on (the next point starts cold).
    Returns one row per amplitude (`COLUMNS`).
    """
    biped = models.load_model("aoustin7", params_set=params_set)
    rows = []
    warm = None
    for a_deg in amplitudes_deg:
        t0 = time.perf_counter()
        row: dict[str, Any] = {
            "params_set": params_set,
            "L": L,
            "T": T,
            "arm_amplitude_deg": float(a_deg),
            "starts": starts,
        }
        try:
            try:
                step = ballistic.solve_ballistic(
                    biped, L=L, T=T, arm_amplitude=np.radians(a_deg), branch=branch, warm_start=warm
                )
            except GaitsimError:
                if warm is None:
                    raise
                step = ballistic.solve_ballistic(
                    biped, L=L, T=T, arm_amplitude=np.radians(a_deg), branch=branch
                )
            warm = step
            ds = impulsive.solve_double_support(
                biped,
                step.qpos[-1],
                step.qvelT,
                biped.mirror(step.qvel0),
                hind="left_tip",
                landing="right_tip",
                mu=mu,
                approach=approach,
                starts=starts,
            )
            ratios = [
                abs(v[0]) / v[1] if v[1] > 0 else np.inf
                for v in (ds.impulse_R1_minus, ds.impulse_R2, ds.impulse_R2_plus)
            ]
            row.update(
                status="ok",
                W=ds.W,
                admissible=step.admissible,
                min_normal_force=step.min_normal_force,
                min_clearance=step.min_clearance,
                com_excursion=step.com_excursion,
                max_friction_ratio=float(
                    np.max(np.abs(step.ground_force[:, 0]) / step.ground_force[:, 1])
                ),
                impulse_friction_ratio=float(max(ratios)),
                endpoint_residual=step.residual,
                residual_eqs_4_7=ds.residual,
                starts_at_best=ds.report["starts_within_1e-6_of_best"],
                error="",
            )
        except GaitsimError as exc:  # record and go on
            warm = None
            row.update(status="failed", error=str(exc).splitlines()[0][:300])
        row["wall_time"] = time.perf_counter() - t0
        rows.append(row)
    return rows


def optimal_amplitude(rows: Sequence[dict[str, Any]]) -> tuple[float, float, str]:
    """Returns ``(a_opt_deg, W_min, where)`` of one curve.

    The grid minimum is refined by a parabola through it and its neighbours; ``where`` is
    ``"interior"`` or ``"boundary"``.
    """
    ok = sorted(
        (r for r in rows if r.get("status") == "ok"), key=lambda r: float(r["arm_amplitude_deg"])
    )
    if not ok:
        return float("nan"), float("nan"), "none"
    a = np.array([float(r["arm_amplitude_deg"]) for r in ok])
    w = np.array([float(r["W"]) for r in ok])
    i = int(np.argmin(w))
    if i == 0 or i == a.size - 1:
        return float(a[i]), float(w[i]), "boundary"
    coef = np.polyfit(a[i - 1 : i + 2], w[i - 1 : i + 2], 2)
    if coef[0] <= 0:
        return float(a[i]), float(w[i]), "interior"
    a_opt = -coef[1] / (2 * coef[0])
    return float(a_opt), float(np.polyval(coef, a_opt)), "interior"


def write_csv_atomic(path: str | os.PathLike[str], rows: Sequence[dict[str, Any]]) -> Path:
    """Writes rows (`COLUMNS`) to a CSV through a temporary file renamed into place."""
    path = Path(path)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=COLUMNS, extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: (f"{v:.10g}" if isinstance(v, float) else v) for k, v in row.items()})
    with atomic_path(path) as tmp:
        tmp.write_text(buf.getvalue())
    return path


def _progress(done: int, total: int, points: int, t0: float, stream) -> None:
    elapsed = time.perf_counter() - t0
    eta = elapsed / done * (total - done) if done else float("nan")
    if stream.isatty():
        bar = "#" * int(30 * done / total)
        stream.write(
            f"\r[{bar:<30}] {done}/{total} curves, {points} points, {elapsed:5.0f} s,"
            f" ETA {eta:5.0f} s"
        )
        if done == total:
            stream.write("\n")
    else:
        stream.write(
            f"sweep: {done}/{total} curves, {points} points, {elapsed:.0f} s elapsed,"
            f" ETA {eta:.0f} s\n"
        )
    stream.flush()


def sweep(
    *,
    params_sets: Sequence[str],
    Ls: Sequence[float],
    Ts: Sequence[float],
    amplitudes_deg: Sequence[float],
    out: str | os.PathLike[str] | None = None,
    workers: int | None = None,
    branch: str = "knee-forward",
    mu: float | None = None,
    approach: bool = False,
    starts: int = 16,
    progress: Callable[[int, int, int, float, Any], None] | None = _progress,
    stream=None,
) -> list[dict[str, Any]]:
    """Runs every (set, L, T) curve over the amplitudes, curves in parallel on local processes.

    Args:
        params_sets: the parameter sets of the grid.
        Ls: the step lengths of the grid.
        Ts: the step durations of the grid.
        amplitudes_deg: the arm amplitudes of the grid, in degrees.
        out: CSV path, rewritten atomically as each curve finishes (None: no file).
        workers: processes (default: the machine's cores; 1 runs in this process).
        branch: as `run_curve`.
        mu: as `run_curve`.
        approach: as `run_curve`.
        starts: as `run_curve`.
        progress: progress callback ``(done, total, points, t0, stream)``; None for silence.
        stream: where progress goes (default stderr).

    Returns:
        All rows, sorted by (set, L, T, amplitude).
    """
    stream = stream or sys.stderr
    curves = [(s, float(L), float(T)) for s in params_sets for L in Ls for T in Ts]
    amps = [float(a) for a in amplitudes_deg]
    workers = workers or os.cpu_count() or 1
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()

    def key(r: dict[str, Any]) -> tuple:
        return (r["params_set"], r["L"], r["T"], r["arm_amplitude_deg"])

    def finish(new_rows: list[dict[str, Any]], done: int) -> None:
        rows.extend(new_rows)
        rows.sort(key=key)
        if out is not None:
            write_csv_atomic(out, rows)
        if progress is not None:
            progress(done, len(curves), len(rows), t0, stream)

    kwargs = {"branch": branch, "mu": mu, "approach": approach, "starts": starts}
    if workers == 1:
        for i, (s, L, T) in enumerate(curves, 1):
            finish(run_curve(s, L, T, amps, **kwargs), i)
    else:
        with concurrent.futures.ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(run_curve, s, L, T, amps, **kwargs) for s, L, T in curves]
            for i, fut in enumerate(concurrent.futures.as_completed(futures), 1):
                finish(fut.result(), i)
    return rows
