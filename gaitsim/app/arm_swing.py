"""W versus arm amplitude (Aoustin & Formal'skii, sec. V, Figs. 4-5) on the sweep executor.

Each curve (parameter set, L, T) is one chain of `gaitsim.sweep`: its amplitudes are solved in
increasing order with continuation (the ballistic solution at one amplitude warm-starts the
next), a failed point records its error and the curve goes on cold.
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gaitsim.app import plans
from gaitsim.app import sweep as executor

__all__ = [
    "STUDY_COLUMNS",
    "load_study",
    "optimal_amplitude",
    "run_curve",
    "run_study",
    "study_curve",
    "sweep",
]


def sweep(
    *,
    params_sets: Sequence[str],
    Ls: Sequence[float],
    Ts: Sequence[float],
    amplitudes_deg: Sequence[float],
    out: str | os.PathLike[str] | None = None,
    executor_name: str = "local",
    workers: int | None = None,
    branch: str = "knee-forward",
    mu: float | None = None,
    approach: bool = False,
    starts: int = 16,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Runs every (set, L, T) curve over the amplitudes with `gaitsim.sweep.run_sweep`.

    Args:
        params_sets: aoustin7 parameter sets.
        Ls: half-step lengths, m.
        Ts: single-support durations, s.
        amplitudes_deg: arm amplitudes a = q6(0), deg.
        out: the CSV (its points go to ``OUT.points/``); None uses a temporary folder.
        executor_name: ``serial``, ``local`` or ``dask`` (in-process cluster).
        workers: processes for ``local``; 1 means ``serial``.
        branch: ballistic branch.
        mu: friction cone on the impulsive reactions, or None.
        approach: require the landing tip to approach the floor.
        starts: local solves of the W minimisation per point.
        progress: print progress.

    Returns:
        One row per point (parameters, status, W, admissibility, margins, timing).
    """
    plan = plans.ballistic_chains(
        params_sets, Ls, Ts, amplitudes_deg, branch=branch, mu=mu, approach=approach, starts=starts
    )
    name = "serial" if workers == 1 else executor_name
    if out is not None:
        return executor.run_sweep(
            "ballistic", plan, out=out, executor=name, workers=workers, progress=progress
        )
    with tempfile.TemporaryDirectory() as tmp:
        return executor.run_sweep(
            "ballistic",
            plan,
            out=Path(tmp) / "curves.csv",
            executor=name,
            workers=workers,
            progress=progress,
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
    """Solves one W(a) curve in this process, with continuation; one row per amplitude."""
    return sweep(
        params_sets=[params_set],
        Ls=[L],
        Ts=[T],
        amplitudes_deg=amplitudes_deg,
        workers=1,
        branch=branch,
        mu=mu,
        approach=approach,
        starts=starts,
        progress=False,
    )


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


# --- the committed study (results/aoustin7_arm_swing*.csv) ---------------------------------------
STUDY_CURVES = ((0.45, 0.45), (0.45, 0.5), (0.45, 0.55), (0.4, 0.5), (0.5, 0.5))  # (L m, T s)
STUDY_AMPLITUDES = tuple(float(a) for a in range(0, 121, 4))  # a = q6(0), deg
STUDY_OPTIONS = {
    "paper": {"mu": None, "approach": False},
    "physical": {"mu": 1.0, "approach": True},
}
STUDY_COLUMNS = (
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


def _ds_row(biped, step, options: dict[str, Any], starts: int) -> dict[str, Any]:
    from gaitsim.errors import GaitsimError
    from gaitsim.gaits import aoustin

    t0 = time.perf_counter()
    try:
        ds = aoustin.double_support(biped, step, starts=starts, **options)
    except GaitsimError as exc:
        return {"status": "infeasible", "error": str(exc), "starts": starts}
    ratios = [
        abs(v[0]) / v[1] if v[1] > 0 else float("inf")
        for v in (ds.impulse_R1_minus, ds.impulse_R2, ds.impulse_R2_plus)
    ]
    return {
        "status": "ok",
        "W": ds.W,
        "impulse_friction_ratio": max(ratios),
        "residual_eqs_4_7": ds.residual,
        "starts_at_best": ds.report["starts_within_1e-6_of_best"],
        "starts": ds.report["starts"],
        "W_median_of_starts": ds.report["median_W"],
        "W_worst_of_starts": ds.report["worst_W"],
        "ds_wall_time": time.perf_counter() - t0,
    }


def study_curve(
    params_set: str,
    L: float,
    T: float,
    amplitudes_deg: Sequence[float],
    *,
    starts: int = 24,
    option_names: Sequence[str] = tuple(STUDY_OPTIONS),
) -> dict[str, list[dict[str, Any]]]:
    """One W(a) curve for every option set of `STUDY_OPTIONS`, one BVP per amplitude.

    The amplitudes are solved in order, each BVP warm-started from the previous solution (and
    its Broyden Jacobian); a failed BVP records its error and the next amplitude starts cold.
    ``option_names`` picks the double supports solved per BVP (keys of `STUDY_OPTIONS`).
    Returns ``{option name: rows}`` with the columns of `STUDY_COLUMNS` (plus the spread of the
    double-support starts).
    """
    from gaitsim import models
    from gaitsim.errors import GaitsimError
    from gaitsim.gaits import ballistic

    biped = models.load_model("aoustin7", params_set=params_set)
    out: dict[str, list[dict[str, Any]]] = {name: [] for name in option_names}
    warm = None
    for a in amplitudes_deg:
        base = {"params_set": params_set, "L": L, "T": T, "arm_amplitude_deg": float(a)}
        t0 = time.perf_counter()
        try:
            step = ballistic.solve_ballistic(
                biped, L=L, T=T, arm_amplitude=float(np.radians(a)), warm_start=warm
            )
        except GaitsimError as exc:
            warm = None
            for rows in out.values():
                rows.append({**base, "status": "failed", "error": str(exc), "starts": starts})
            continue
        warm = step
        bvp_time = time.perf_counter() - t0
        motion = {
            "admissible": bool(step.admissible),
            "min_normal_force": step.min_normal_force,
            "min_clearance": step.min_clearance,
            "com_excursion": step.com_excursion,
            "max_friction_ratio": float(
                np.max(np.abs(step.ground_force[:, 0]) / step.ground_force[:, 1])
            ),
            "endpoint_residual": step.residual,
        }
        for name in option_names:
            ds = _ds_row(biped, step, STUDY_OPTIONS[name], starts)
            row = {**base, **motion, **ds, "bvp_wall_time": bvp_time}
            row["wall_time"] = bvp_time + ds.get("ds_wall_time", 0.0)
            out[name].append(row)
    return out


def run_study(
    out_dir: str | os.PathLike[str],
    *,
    params_sets: Sequence[str] = ("decimal", "printed", "winter"),
    curves: Sequence[tuple[float, float]] = STUDY_CURVES,
    amplitudes_deg: Sequence[float] = STUDY_AMPLITUDES,
    workers: int = 2,
    starts: int = 24,
    progress: bool = False,
) -> dict[str, Path]:
    """Runs the arm-swing study and writes its two CSVs atomically into ``out_dir``.

    ``aoustin7_arm_swing.csv``: the paper's double support (no friction cone, no approach);
    ``aoustin7_arm_swing_physical.csv``: mu = 1 and the approach condition.

    Each finished curve is also kept in ``out_dir/.study_partial/`` (JSON). Returns the
    written paths by option name.
    """
    import concurrent.futures

    from gaitsim import jsonio
    from gaitsim.atomic import write_text_atomic

    jobs = [(s, L, T) for L, T in curves for s in params_sets]
    results: dict[tuple, dict[str, list[dict[str, Any]]]] = {}
    partial = Path(out_dir) / ".study_partial"
    partial.mkdir(parents=True, exist_ok=True)

    def done(job: tuple, res: dict[str, list[dict[str, Any]]]) -> None:
        results[job] = res
        write_text_atomic(partial / ("_".join(map(str, job)) + ".json"), jsonio.dumps(res))
        if progress:
            print(f"curve {job} done ({len(results)}/{len(jobs)})", flush=True)

    if workers <= 1:
        for job in jobs:
            done(job, study_curve(*job, amplitudes_deg, starts=starts))
    else:
        with concurrent.futures.ProcessPoolExecutor(workers) as pool:
            futures = {
                pool.submit(study_curve, *job, list(amplitudes_deg), starts=starts): job
                for job in jobs
            }
            for fut in concurrent.futures.as_completed(futures):
                done(futures[fut], fut.result())
    paths = {}
    for name in STUDY_OPTIONS:
        rows = [r for job in jobs for r in results[job][name]]
        suffix = "" if name == "paper" else f"_{name}"
        paths[name] = _write_rows(Path(out_dir) / f"aoustin7_arm_swing{suffix}.csv", rows)
    return paths


def _write_rows(path: Path, rows: list[dict[str, Any]]) -> Path:
    from gaitsim.atomic import write_csv_atomic

    extra = [k for r in rows for k in r if k not in STUDY_COLUMNS]
    fields = list(STUDY_COLUMNS) + list(dict.fromkeys(extra))
    formatted = ({k: _fmt(v) for k, v in r.items()} for r in rows)
    return write_csv_atomic(path, fields, formatted, lineterminator="\n")


def _fmt(v: Any) -> Any:
    if isinstance(v, float):
        return f"{v:.10g}"
    return v


def load_study(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Reads a study CSV back: numbers as floats, ``admissible`` as bool."""
    import csv

    rows = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            row: dict[str, Any] = {}
            for k, v in r.items():
                if k in ("params_set", "status", "error"):
                    row[k] = v
                elif k == "admissible":
                    row[k] = v == "True"
                else:
                    row[k] = float(v) if v not in ("", None) else float("nan")
            rows.append(row)
    return rows
