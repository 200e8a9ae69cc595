"""One sweep executor behind every ``gaitsim sweep ...``: serial, local processes or Dask.

A sweep is a list of *chains*; a chain is an ordered list of points (parameter dicts) solved one
after the other by a pure module-level function, so that a generator that supports it can
warm-start a point from the previous one (continuation). Each finished point, successful or
failed, is written atomically to the results store as one JSON file named by the hash of its
parameters; ``resume`` skips every stored point (and seeds the chain's continuation from the last
stored one), so an interrupted sweep (Ctrl-C, ``kill -9``) recomputes nothing that finished,
loses nothing and duplicates nothing. The CSV of all rows is rewritten atomically as chains end.

Executors:

* ``serial``: in this process;
* ``local``: `concurrent.futures.ProcessPoolExecutor` on this machine's cores;
* ``dask``: a `dask.distributed` cluster: ``address`` = a scheduler address (``tcp://...``),
  ``"inprocess"`` for an in-process ``LocalCluster`` (threads; what CI runs), or
  ``"slurm:FILE"`` for a ``dask_jobqueue.SLURMCluster`` configured from a JSON file of its
  keyword arguments plus ``"jobs"`` (how many jobs to scale to).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from gaitsim import jsonio
from gaitsim.app import pipelines
from gaitsim.atomic import atomic_path
from gaitsim.errors import GaitsimError, ModelError

__all__ = [
    "EXECUTORS",
    "GENERATORS",
    "point_key",
    "run_chain",
    "run_sweep",
    "load_rows",
    "solve_cyclic",
]

EXECUTORS = ("serial", "local", "dask")


def point_key(params: dict[str, Any]) -> str:
    """Returns the store key of a point: a hash of its canonical JSON parameters."""
    text = json.dumps(params, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:20]


# --- point functions (pure, module level: they run in any process) ------------------------------
def _ballistic_point(
    params: dict[str, Any], warm: dict[str, Any] | None
) -> tuple[dict[str, Any], dict]:
    import numpy as np

    from gaitsim import impulsive, models
    from gaitsim.gaits import ballistic

    biped = models.load_model("aoustin7", params_set=params["params_set"])
    step = ballistic.solve_ballistic(
        biped,
        L=params["L"],
        T=params["T"],
        arm_amplitude=float(np.radians(params["arm_amplitude_deg"])),
        branch=params.get("branch", "knee-forward"),
        warm_start=warm,
    )
    ds = impulsive.solve_double_support(
        biped,
        step.qpos[-1],
        step.qvelT,
        biped.mirror(step.qvel0),
        hind="left_tip",
        landing="right_tip",
        mu=params.get("mu"),
        approach=bool(params.get("approach", False)),
        starts=int(params.get("starts", 16)),
    )
    row = {
        "W": ds.W,
        "admissible": bool(step.admissible),
        "min_normal_force": step.min_normal_force,
        "min_clearance": step.min_clearance,
        "com_excursion": step.com_excursion,
        "endpoint_residual": step.residual,
        "residual_eqs_4_7": ds.residual,
    }
    # continuation state for the next point: the motion at the 9 shooting nodes
    idx = np.linspace(0, step.t.size - 1, 9).round().astype(int)
    state = {
        "t": step.t[idx].tolist(),
        "qpos": step.qpos[idx].tolist(),
        "qvel": step.qvel[idx].tolist(),
        "T": step.T,
    }
    return row, state


def _arm_period_point(
    params: dict[str, Any], warm: dict[str, Any] | None
) -> tuple[dict[str, Any], dict]:
    from gaitsim import models, pendulum

    biped = models.load_model("kaddar9", arms="passive", k=params["k"])
    measured = pendulum.measure_arm_period(biped, amplitude=params.get("amplitude", 0.01))
    return {"period": measured, "formula": models.summary(biped)["arm_period"]}, {}


def _cyclic_better(a, b):
    """The better of two gaits: feasible first, then lower C_Gamma (else the larger margin)."""
    if a is None:
        return b
    if a.feasible != b.feasible:
        return a if a.feasible else b
    if a.feasible:
        return a if a.cost <= b.cost else b
    return a if a.solver["worst_margin"] >= b.solver["worst_margin"] else b


def solve_cyclic(
    arms: str,
    speed: float,
    *,
    k: float = 0.0,
    mu: float = 0.7,
    arm_limit_deg: float | None = 60.0,
    maxiter: int = 200,
    x0: Sequence[float] | None = None,
    starts: int = 1,
    seed: int = 0,
):
    """Optimises one cyclic kaddar9 step from ``x0`` (a warm start) and cold starts.

    ``starts`` > 1 runs the systematic multi-start `cyclic_multistart.optimize_multistart`
    (``starts`` starts over step length, arm phase and Tds/T from ``seed``, plus the warm
    start) and keeps the best (feasible first, then the lower C_Gamma, else the larger worst
    margin); its report, with the spread of the local optima, is ``gait.solver["multistart"]``.
    With one start and a warm start, the cold start runs only when the warm one ends
    infeasible. ``maxiter`` 0 evaluates the start points without optimising.

    Returns:
        (gait, start): the `CyclicGait` and where it came from: ``"warm"``, ``"cold"`` (start
        0), ``"cold-retry"`` (start 0 after an infeasible warm start) or ``"start-j"``.
    """
    import numpy as np

    from gaitsim.gaits import cyclic, cyclic_multistart

    problem = cyclic.problem_for(arms, speed=speed, k=k, mu=mu, arm_limit_deg=arm_limit_deg)
    warm = [] if x0 is None or len(x0) != len(problem.layout.names) else [np.asarray(x0, float)]
    if starts <= 1:
        best, label = None, ""
        if warm:
            best, label = cyclic.optimize(problem, warm[0], maxiter=maxiter), "warm"
            if best.feasible:
                return best, label
        cold = cyclic.optimize(problem, maxiter=maxiter)
        if best is None or _cyclic_better(best, cold) is cold:
            best, label = cold, "cold-retry" if warm else "cold"
        return best, label
    gait = cyclic_multistart.optimize_multistart(
        problem, starts=starts, seed=seed, warm=warm, maxiter=maxiter
    )
    label = gait.solver["multistart"]["best"]
    return gait, {"start-0": "cold", "warm-0": "warm"}.get(label, label)


def _cyclic_point(
    params: dict[str, Any], warm: dict[str, Any] | None
) -> tuple[dict[str, Any], dict]:
    """One optimal cyclic kaddar9 step (Kaddar et al. 2015), warm-started from the chain's last.

    Params: ``arms``, ``k``, ``speed`` and optionally ``mu``, ``arm_limit_deg``, ``maxiter``
    (0: no optimisation), ``starts`` (default 1; more: the multi-start of `solve_cyclic`) and
    its ``seed`` (default 0),
    ``replay_steps`` (default 10; 0 skips the physics replay). See `solve_cyclic` for the warm
    start and its cold retry.
    """
    import numpy as np

    from gaitsim import models

    arms = params["arms"]
    x0 = warm.get("x") if isinstance(warm, dict) and warm.get("arms") == arms else None
    if isinstance(warm, list):
        x0 = warm
    gait, start = solve_cyclic(
        arms,
        float(params["speed"]),
        k=float(params.get("k", 0.0)),
        mu=float(params.get("mu", 0.7)),
        arm_limit_deg=params.get("arm_limit_deg", 60.0),
        maxiter=int(params.get("maxiter", 200)),
        x0=x0,
        starts=int(params.get("starts", 1)),
        seed=int(params.get("seed", 0)),
    )
    problem = gait.problem
    multi = gait.solver.get("multistart")
    traj = gait.trajectory(refine=int(params.get("refine", 10)))
    prov = traj.provenance
    summary = models.summary(problem.biped)
    period = summary.get("arm_period")
    row = {
        "C_Gamma": float(gait.cost),
        "feasible": bool(gait.feasible),
        "fine_check_passed": bool(prov.solver["fine_check"]["passed"]),
        "worst_margin": float(gait.solver["worst_margin"]),
        "d": float(prov.parameters["d"]),
        "T": float(prov.parameters["T"]),
        "Tds_over_T": float(prov.parameters["Tds_over_T"]),
        "arm_amplitude_deg": float(np.degrees(gait.arm_amplitude())),
        "iterations": int(gait.solver["iterations"]),
        "wall_time_s": float(gait.solver["wall_time_s"]),
        "solver_message": str(gait.solver["message"]),
        "start": start,
        # the spread of the multi-start's feasible local optima (None with one start)
        **{
            f"starts_{name}": (multi or {}).get(key)
            for name, key in (
                ("feasible", "feasible"),
                ("reached_best", "reached_best"),
                ("cost_median", "cost_median"),
                ("cost_worst", "cost_worst"),
            )
        },  # fmt: skip
        "arm_period_s": None if period is None else float(period),
        "stride_over_To": None if period is None else 2.0 * float(prov.parameters["T"]) / period,
        **pipelines.replay_verdict(traj, int(params.get("replay_steps", 10))),
        # the same gait under the reference torques plus PD (replay.feedforward)
        **pipelines.replay_verdict(
            traj,
            int(params.get("replay_steps", 10)),
            controller="feedforward",
            prefix="replay_ff",
        ),
    }
    return row, {"arms": arms, "x": np.asarray(gait.x, float).tolist()}


GENERATORS: dict[str, Callable[[dict[str, Any], dict | None], tuple[dict[str, Any], dict]]] = {
    "ballistic": _ballistic_point,
    "arm_period": _arm_period_point,
    "cyclic": _cyclic_point,
}


# --- the store ----------------------------------------------------------------------------------
def _store(out: Path) -> Path:
    return out.with_name(out.name + ".points")


def _point_files(store: Path) -> list[Path]:
    """The stored points (temporary files of an interrupted write start with a dot)."""
    return sorted(p for p in store.glob("*.json") if not p.name.startswith("."))


def _write_point(store: Path, record: dict[str, Any]) -> None:
    with atomic_path(store / f"{record['key']}.json") as tmp:
        tmp.write_text(jsonio.dumps(record, indent=None))


def _read_point(store: Path, key: str) -> dict[str, Any] | None:
    path = store / f"{key}.json"
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None  # a foreign or damaged file: recompute the point


def run_chain(
    generator: str, chain: Sequence[dict[str, Any]], store: str, resume: bool
) -> list[dict[str, Any]]:
    """Solves one chain of points in order, persisting each finished point; returns the records.

    Module level and pure in its inputs, so it runs in any executor.
    """
    fn = GENERATORS[generator]
    folder = Path(store)
    records = []
    warm = None
    for params in chain:
        key = point_key({"generator": generator, **params})
        old = _read_point(folder, key) if resume else None
        if old is not None:
            records.append(old)
            warm = old.get("state") or None
            continue
        t0 = time.perf_counter()
        record: dict[str, Any] = {"key": key, "generator": generator, "params": dict(params)}
        try:
            row, state = fn(dict(params), warm)
            record.update(status="ok", result=row, error="", state=state)
            warm = state or None
        except GaitsimError as exc:  # record and go on; the chain continues cold
            record.update(
                status="failed", result={}, error=str(exc).splitlines()[0][:300], state={}
            )
            warm = None
        record["wall_time"] = time.perf_counter() - t0
        _write_point(folder, record)
        records.append(record)
    return records


def load_rows(out: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Reads the stored points of a sweep (the ``OUT.points`` folder) as flat rows."""
    store = _store(Path(out))
    rows = []
    for path in _point_files(store):
        rec = json.loads(path.read_text())
        rows.append(_flat(rec))
    return rows


def _flat(rec: dict[str, Any]) -> dict[str, Any]:
    return {
        **rec["params"],
        "status": rec["status"],
        **rec.get("result", {}),
        "error": rec.get("error", ""),
        "wall_time": rec.get("wall_time", 0.0),
    }


def _write_csv(out: Path, records: list[dict[str, Any]]) -> None:
    rows = [_flat(r) for r in records]
    fields: list[str] = []
    for r in rows:
        fields += [k for k in r if k not in fields]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=fields)
    writer.writeheader()
    for r in rows:
        writer.writerow({k: (f"{v:.12g}" if isinstance(v, float) else v) for k, v in r.items()})
    with atomic_path(out) as tmp:
        tmp.write_text(buf.getvalue())


def _progress(done: int, total: int, t0: float, stream) -> None:
    elapsed = time.perf_counter() - t0
    eta = elapsed / done * (total - done) if done else float("nan")
    if stream.isatty():
        bar = "#" * int(30 * done / max(total, 1))
        stream.write(f"\r[{bar:<30}] {done}/{total} chains  {elapsed:5.0f} s  ETA {eta:5.0f} s")
        if done == total:
            stream.write("\n")
    else:
        stream.write(f"sweep: {done}/{total} chains, {elapsed:.0f} s elapsed, ETA {eta:.0f} s\n")
    stream.flush()


def _dask_client(address: str):
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - the sweep extra is missing
        raise ModelError(
            "--executor dask needs the sweep extra: pip install 'gaitsim[sweep]'"
        ) from exc
    if address in ("", "inprocess"):
        cluster = LocalCluster(
            processes=False,
            n_workers=1,
            threads_per_worker=os.cpu_count() or 1,
            dashboard_address=None,
        )
        return Client(cluster), cluster
    if address.startswith("slurm:"):
        try:
            from dask_jobqueue import SLURMCluster
        except ImportError as exc:  # pragma: no cover
            raise ModelError(
                "a SLURM cluster needs dask-jobqueue: pip install 'gaitsim[sweep]'"
            ) from exc
        config = json.loads(Path(address[len("slurm:") :]).read_text())
        jobs = int(config.pop("jobs", 1))
        cluster = SLURMCluster(**config)
        cluster.scale(jobs=jobs)
        return Client(cluster), cluster
    return Client(address), None


def run_sweep(
    generator: str,
    chains: Sequence[Sequence[dict[str, Any]]],
    *,
    out: str | os.PathLike[str],
    executor: str = "serial",
    workers: int | None = None,
    address: str = "inprocess",
    resume: bool = False,
    progress: bool = True,
    stream=None,
) -> list[dict[str, Any]]:
    """Runs a sweep and returns its rows (flat dicts), in chain order.

    Args:
        generator: a key of `GENERATORS` (``"ballistic"``, ``"arm_period"``, ``"cyclic"``).
        chains: lists of point parameter dicts; points of one chain run in order.
        out: the CSV; the points are stored beside it in ``OUT.points/``.
        executor: ``serial``, ``local`` or ``dask``.
        workers: processes for ``local`` (default: the machine's cores).
        address: the Dask cluster for ``dask`` (see the module docstring).
        resume: reuse stored points instead of recomputing them.
        progress: print progress (a bar with ETA on a terminal, plain lines otherwise).
        stream: where progress goes (default stderr).

    Raises:
        ModelError: unknown generator or executor, or a store that exists without ``resume``.
    """
    if generator not in GENERATORS:
        raise ModelError(f"unknown sweep generator {generator!r}; available: {sorted(GENERATORS)}")
    if executor not in EXECUTORS:
        raise ModelError(f"--executor must be one of {list(EXECUTORS)}, got {executor!r}")
    out = Path(out)
    store = _store(out)
    if store.exists() and _point_files(store) and not resume:
        raise ModelError(
            f"{store} holds points of an earlier sweep; pass --resume to continue it or remove it"
        )
    store.mkdir(parents=True, exist_ok=True)
    stream = stream or sys.stderr
    t0 = time.perf_counter()
    results: dict[int, list[dict[str, Any]]] = {}

    def finish(i: int, records: list[dict[str, Any]]) -> None:
        results[i] = records
        _write_csv(out, [r for j in sorted(results) for r in results[j]])
        if progress:
            _progress(len(results), len(chains), t0, stream)

    args = [(generator, list(chain), str(store), resume) for chain in chains]
    if executor == "serial":
        for i, a in enumerate(args):
            finish(i, run_chain(*a))
    elif executor == "local":
        import concurrent.futures

        with concurrent.futures.ProcessPoolExecutor(
            max_workers=workers or os.cpu_count() or 1
        ) as pool:
            futures = {pool.submit(run_chain, *a): i for i, a in enumerate(args)}
            for fut in concurrent.futures.as_completed(futures):
                finish(futures[fut], fut.result())
    else:
        from dask.distributed import as_completed

        client, cluster = _dask_client(address)
        try:
            futures = {client.submit(run_chain, *a, pure=False): i for i, a in enumerate(args)}
            for fut in as_completed(list(futures)):
                finish(futures[fut], fut.result())
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    if not chains:
        _write_csv(out, [])
    return [_flat(r) for i in sorted(results) for r in results[i]]
