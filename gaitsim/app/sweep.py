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

Size: the executor, its store and the three point functions of the sweeps (``solve_cyclic`` is
being reworked in another issue; the store moves to its own module after that lands).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import signal
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from gaitsim import jsonio
from gaitsim.app import pipelines
from gaitsim.atomic import atomic_path, write_csv_atomic
from gaitsim.errors import GaitsimError, ModelError

__all__ = [
    "EXECUTORS",
    "GENERATORS",
    "point_key",
    "read_point",
    "run_chain",
    "run_point",
    "run_sweep",
    "load_rows",
    "cyclic_verdicts",
    "format_row",
    "solve_cyclic",
    "write_point",
]

EXECUTORS = ("serial", "local", "dask")
PLAN = "sweep.json"  # the store's sweep: generator and chains; --resume must match it


def point_key(params: dict[str, Any]) -> str:
    """Returns the store key of a point: a hash of its canonical JSON parameters."""
    text = json.dumps(params, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:20]


# --- point functions (pure, module level: they run in any process) ------------------------------
def _ballistic_point(
    params: dict[str, Any], warm: dict[str, Any] | None
) -> tuple[dict[str, Any], dict]:
    import numpy as np

    from gaitsim import models
    from gaitsim.gaits import aoustin, ballistic

    biped = models.load_model("aoustin7", params_set=params["params_set"])
    step = ballistic.solve_ballistic(
        biped,
        L=params["L"],
        T=params["T"],
        arm_amplitude=float(np.radians(params["arm_amplitude_deg"])),
        branch=params.get("branch", "knee-forward"),
        warm_start=warm,
    )
    ds = aoustin.double_support(
        biped,
        step,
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
    # continuation state for the next point: the motion at the 9 shooting nodes. The Broyden
    # Jacobian (report["jacobian"], 105 x 105) is left out of the stored state on purpose: with
    # the compiled integrators a fresh finite-difference Jacobian costs about three residuals,
    # and 60 warm BVPs took 7.10 s without it against 7.15 s with it (same solutions to 1e-10).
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


def cyclic_problem(params: dict[str, Any]):
    """The `cyclic_eval.StepProblem` of a cyclic sweep point's params (their defaults absent)."""
    from gaitsim.gaits import cyclic

    p = params
    return cyclic.problem_for(
        p["arms"], speed=float(p["speed"]), k=float(p.get("k", 0.0)), mu=float(p.get("mu", 0.7)),
        arm_limit_deg=p.get("arm_limit_deg", 60.0), d_max=float(p.get("d_max", 1.0)),
        takeoff_margin=float(p.get("takeoff_margin", 0.0)), landing_decel=p.get("landing_decel"),
    )  # fmt: skip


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
    d_max: float = 1.0,
    takeoff_margin: float = 0.0,
    landing_decel: float | None = None,
    refine: int = 10,
):
    """Optimises one cyclic kaddar9 step from ``x0`` (a warm start) and cold starts.

    ``starts`` > 1 runs the systematic multi-start `cyclic_multistart.optimize_multistart`
    (``starts`` starts over step length, arm phase and Tds/T from ``seed``, plus the warm
    start) and keeps the best (consistent on the grid ``refine`` times finer first, then
    feasible at the nodes, each by the lower C_Gamma, else the larger worst margin); its
    report, with the spread of the local optima, is ``gait.solver["multistart"]``.
    With one start and a warm start, the cold start runs only when the warm one ends
    infeasible. ``maxiter`` 0 evaluates the start points without optimising. ``d_max`` bounds
    the step length (our bound; lifted to show whether an optimum depends on it);
    ``takeoff_margin`` and ``landing_decel`` are the opt-in gait margins of
    `cyclic_eval.StepProblem` (defaults: the paper's constraints).

    Returns:
        (gait, start): the `CyclicGait` and where it came from: ``"warm"``, ``"cold"`` (start
        0), ``"cold-retry"`` (start 0 after an infeasible warm start) or ``"start-j"``.
    """
    import numpy as np

    from gaitsim.gaits import cyclic, cyclic_multistart

    problem = cyclic.problem_for(
        arms, speed=speed, k=k, mu=mu, arm_limit_deg=arm_limit_deg, d_max=d_max,
        takeoff_margin=takeoff_margin, landing_decel=landing_decel,
    )  # fmt: skip
    warm = [] if x0 is None or len(x0) != len(problem.layout.names) else [np.asarray(x0, float)]
    if starts <= 1:
        best, label = None, ""
        if warm:
            best, label = cyclic.optimize(problem, warm[0], maxiter=maxiter), "warm"
            if best.feasible:
                return best, label
        cold = cyclic.optimize(problem, maxiter=maxiter)
        if best is None or cyclic_multistart.better(best, cold) is cold:
            best, label = cold, "cold-retry" if warm else "cold"
        return best, label
    gait = cyclic_multistart.optimize_multistart(
        problem, starts=starts, seed=seed, warm=warm, maxiter=maxiter, refine=refine
    )
    label = gait.solver["multistart"]["best"]
    return gait, {"start-0": "cold", "warm-0": "warm"}.get(label, label)


def _cyclic_point(
    params: dict[str, Any], warm: dict[str, Any] | None
) -> tuple[dict[str, Any], dict]:
    """One optimal cyclic kaddar9 step (Kaddar et al. 2015), warm-started from the chain's last.

    Params: ``arms``, ``k``, ``speed`` and optionally ``mu``, ``arm_limit_deg``, ``maxiter``
    (0: no optimisation), ``starts`` (default 1; more: the multi-start of `solve_cyclic`) and
    its ``seed`` (default 0), ``d_max`` (the step-length bound, default 1.0 m),
    ``takeoff_margin`` (m/s, default 0) and ``landing_decel`` (m/s^2, default none),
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
        d_max=float(params.get("d_max", 1.0)),
        takeoff_margin=float(params.get("takeoff_margin", 0.0)),
        landing_decel=params.get("landing_decel"),
        refine=int(params.get("refine", 10)),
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
        **cyclic_verdicts(traj, int(params.get("replay_steps", 10))),
    }
    return row, {"arms": arms, "x": np.asarray(gait.x, float).tolist()}


#: the sweep-row prefix of each controller's replay verdict
VERDICT_PREFIXES = {
    "computed-torque": "replay",
    "feedforward": "replay_ff",
    "wbc": "replay_wbc",
    "wbc-soft": "replay_wbcs",
}


def cyclic_verdicts(
    traj: Any, steps: int, controllers: Sequence[str] | None = None
) -> dict[str, Any]:
    """The replay verdicts of a cyclic optimum under the four controllers (sweep-row fields).

    ``replay_*``: computed torque; ``replay_ff_*``: the reference torques plus PD
    (`replay.feedforward`); ``replay_wbc_*``: the rigid-contact whole-body QP
    (`replay.wbc.WholeBodyQP`); ``replay_wbcs_*``: the soft-contact whole-body controller
    (`replay.wbc.SoftWholeBody`), the default (``"auto"``) on kaddar9's flat feet.
    ``controllers`` names a subset (`VERDICT_PREFIXES`' keys); None: all four.
    """
    out: dict[str, Any] = {}
    for controller, prefix in VERDICT_PREFIXES.items():
        if controllers is None or controller in controllers:
            out.update(pipelines.replay_verdict(traj, steps, controller=controller, prefix=prefix))
    return out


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
    return sorted(p for p in store.glob("*.json") if not p.name.startswith(".") and p.name != PLAN)


def write_point(store: Path, record: dict[str, Any]) -> None:
    """Persists a point's record atomically as ``store/KEY.json``."""
    with atomic_path(store / f"{record['key']}.json") as tmp:
        tmp.write_text(jsonio.dumps(record, indent=None))


def read_point(store: Path, key: str) -> dict[str, Any] | None:
    """The stored record of ``key`` in ``store``, or None."""
    path = store / f"{key}.json"
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None  # a foreign or damaged file: recompute the point


def run_chain(
    generator: str,
    chain: Sequence[dict[str, Any]],
    store: str,
    resume: bool,
    on_point: Callable[[], None] | None = None,
    time_limit: float | None = None,
) -> list[dict[str, Any]]:
    """Solves one chain of points in order, persisting each finished point; returns the records.

    Module level and pure in its inputs, so it runs in any executor. A point whose generator
    raises is recorded as failed with the error's first line (`GaitsimError`: the message; any
    other exception: its type and message, marked ``internal``) and the chain goes on cold.
    A point that runs past ``time_limit`` seconds (`gaitsim.limits.time_limit`) is a failed
    point too.
    """
    folder = Path(store)
    records = []
    warm = None
    for params in chain:
        key = point_key({"generator": generator, **params})
        old = read_point(folder, key) if resume else None
        if old is not None:
            records.append(old)
            warm = old.get("state") or None
            if on_point is not None:
                on_point()
            continue
        record = run_point(generator, params, warm, key=key, time_limit=time_limit)
        warm = record["state"] or None  # a failed point: the chain goes on cold
        write_point(folder, record)
        records.append(record)
        if on_point is not None:
            on_point()
    return records


def run_point(
    generator: str,
    params: dict[str, Any],
    warm: dict[str, Any] | list | None,
    *,
    key: str | None = None,
    time_limit: float | None = None,
) -> dict[str, Any]:
    """Solves one point warm-started from ``warm``; returns its record (not persisted).

    A point whose generator raises is a failed record with the error's first line
    (`GaitsimError`: the message; any other exception: its type and message, marked
    ``internal``) and an empty state; so is a point past ``time_limit`` seconds.
    """
    from gaitsim import limits

    fn = GENERATORS[generator]
    key = key or point_key({"generator": generator, **params})
    t0 = time.perf_counter()
    record: dict[str, Any] = {"key": key, "generator": generator, "params": dict(params)}
    try:
        with limits.time_limit(time_limit, f"sweep point {key}"):
            row, state = fn(dict(params), warm)
        record.update(status="ok", result=row, error="", state=state)
    except (GaitsimError, ArithmeticError, ValueError, RuntimeError, TypeError) as exc:
        text = str(exc).splitlines()[0][:300] if str(exc) else ""
        if not isinstance(exc, GaitsimError):
            text = f"internal: {type(exc).__name__}: {text}"
        record.update(status="failed", result={}, error=text, state={})
    record["wall_time"] = time.perf_counter() - t0
    return record


def load_rows(out: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Reads the stored points of a sweep (the ``OUT.points`` folder) as flat rows.

    Only the points of the sweep named by the store's ``sweep.json`` are returned (a store
    written before it existed: every point).
    """
    store = _store(Path(out))
    keys = _plan_keys(store)
    rows = []
    for path in _point_files(store):
        if keys is not None and path.stem not in keys:
            continue
        rec = json.loads(path.read_text())
        rows.append(_flat(rec))
    return rows


def _plan_keys(store: Path) -> set[str] | None:
    try:
        plan = json.loads((store / PLAN).read_text())
    except (OSError, ValueError):
        return None
    return {point_key({"generator": plan["generator"], **p}) for c in plan["chains"] for p in c}


def _describe_difference(old: dict[str, Any], new: dict[str, Any]) -> str:
    if old.get("generator") != new["generator"]:
        return f"generator {old.get('generator')!r} != {new['generator']!r}"
    values: dict[str, tuple[set, set]] = {}
    for which, plan in ((0, old), (1, new)):
        for chain in plan.get("chains", []):
            for point in chain:
                for k, v in point.items():
                    values.setdefault(k, (set(), set()))[which].add(json.dumps(v))
    for k, (a, b) in sorted(values.items()):
        if a != b:
            return (
                f"{k}: stored {_few(a)}, requested {_few(b)}"
                if a and b
                else (f"{k}: only in the {'stored' if a else 'requested'} sweep")
            )
    return "the chains group the same points differently"


def _few(values: set[str]) -> str:
    items = sorted(values, key=lambda v: (len(v), v))
    text = ", ".join(items[:4])
    return f"[{text}{', ...' if len(items) > 4 else ''}] ({len(items)} values)"


def _check_plan(store: Path, plan: dict[str, Any], resume: bool) -> None:
    """Refuses a store of another sweep; ``--resume`` needs the same generator and points."""
    points = _point_files(store) if store.exists() else []
    if points and not resume:
        raise ModelError(
            f"{store} holds points of an earlier sweep; pass --resume to continue it or remove it"
        )
    try:
        old = json.loads((store / PLAN).read_text())
    except FileNotFoundError:
        return
    except (OSError, ValueError):
        raise ModelError(f"{store / PLAN} is unreadable: remove {store} to start again") from None
    if resume and json.dumps(old, sort_keys=True) != json.dumps(plan, sort_keys=True):
        raise ModelError(
            f"--resume: {store} holds a sweep with other parameters"
            f" ({_describe_difference(old, plan)}); use another -o or remove {store}"
        )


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
    write_csv_atomic(out, fields, map(format_row, rows))


def format_row(row: dict[str, Any]) -> dict[str, Any]:
    """A CSV row of a sweep: floats to 12 significant digits, the rest as they are."""
    return {k: (f"{v:.12g}" if isinstance(v, float) else v) for k, v in row.items()}


_ADDRESS = re.compile(r"(tcp|tls|ucx|inproc|ws|wss)://[^\s/:]+(:[0-9]{1,5})?/?\Z")
CONNECT_TIMEOUT_S = 10  # a Dask scheduler that does not answer within this is refused, s


def _dask_client(address: str):
    """A Dask client for ``address`` (see the module docstring); `ModelError` when unusable."""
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
        return _slurm_client(address[len("slurm:") :])
    if not _ADDRESS.match(address):
        raise ModelError(
            "--address must be 'inprocess', slurm:CONFIG.json or a scheduler address such as"
            f" tcp://HOST:PORT, got {address!r}"
        )
    try:
        return Client(address, timeout=f"{CONNECT_TIMEOUT_S}s"), None
    except (OSError, TimeoutError, ValueError) as exc:
        raise ModelError(
            f"--address {address!r}: no Dask scheduler answered within {CONNECT_TIMEOUT_S} s"
            f" ({type(exc).__name__})"
        ) from None


def _slurm_client(path: str):
    try:
        config = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise ModelError(
            f"--address slurm:{path}: expected a readable JSON file of SLURMCluster arguments"
            f" ({type(exc).__name__}: {exc})"
        ) from None
    if not isinstance(config, dict):
        raise ModelError(f"--address slurm:{path}: expected a JSON object, got {type(config)}")
    try:
        from dask.distributed import Client
        from dask_jobqueue import SLURMCluster
    except ImportError as exc:  # pragma: no cover
        raise ModelError(
            "a SLURM cluster needs dask-jobqueue: pip install 'gaitsim[sweep]'"
        ) from exc
    jobs = int(config.pop("jobs", 1))
    try:
        cluster = SLURMCluster(**config)
    except (TypeError, ValueError, OSError) as exc:
        raise ModelError(f"--address slurm:{path}: {type(exc).__name__}: {exc}") from None
    cluster.scale(jobs=jobs)
    return Client(cluster), cluster


def _validate_points(generator: str, chains: Sequence[Sequence[dict[str, Any]]]) -> None:
    """Checks every point's numbers against `gaitsim.limits` before any work (the Python API)."""
    from gaitsim import limits

    names = {
        "ballistic": {"L": "L", "T": "T", "arm_amplitude_deg": "arm_amplitude_deg", "mu": "mu"},
        "arm_period": {"k": "arm_k"},
        "cyclic": {
            "speed": "speed",
            "k": "k",
            "mu": "mu",
            "arm_limit_deg": "arm_limit_deg",
            "d_max": "d_max",
            "takeoff_margin": "takeoff_margin",
            "landing_decel": "landing_decel",
        },
    }[generator]
    integers = {"starts": "starts", "maxiter": "maxiter", "replay_steps": "replay_steps"}
    if generator == "cyclic":
        integers["starts"] = "cyclic_starts"
    total = sum(len(c) for c in chains)
    if total > limits.MAX_SWEEP_POINTS:
        raise ModelError(f"a sweep must hold at most {limits.MAX_SWEEP_POINTS} points, got {total}")
    for chain in chains:
        for point in chain:
            for key, value in point.items():
                name = names.get(key) or integers.get(key)
                if name is not None:
                    optional = key in ("mu", "arm_limit_deg", "landing_decel")
                    limits.check(name, value, field=key, optional=optional)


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
    point_time_limit: float | None = None,
) -> list[dict[str, Any]]:
    """Runs a sweep and returns its rows (flat dicts), in chain order.

    Every point is checked against `gaitsim.limits`, the store against the sweep's parameters
    (``OUT.points/sweep.json``: ``resume`` with other parameters is refused, naming the
    difference) and a Dask address by connecting, all before any point runs. Ctrl-C ends the
    sweep within seconds: the local process pool is terminated, the Dask client and cluster are
    closed, every finished point stays stored, and ``resume`` continues.

    Args:
        generator: a key of `GENERATORS` (``"ballistic"``, ``"arm_period"``, ``"cyclic"``).
        chains: lists of point parameter dicts; points of one chain run in order.
        out: the CSV; the points are stored beside it in ``OUT.points/``.
        executor: ``serial``, ``local`` or ``dask``.
        workers: processes for ``local`` (default: the machine's cores).
        address: the Dask cluster for ``dask`` (see the module docstring).
        resume: reuse stored points instead of recomputing them.
        progress: show a tqdm bar of the points on a terminal (`gaitsim.app.progress`).
        stream: unused (kept for callers of the former hand-rolled progress).
        point_time_limit: wall-time limit of each point, s (a point past it is failed; it holds
            in the serial and local executors, not in Dask threads); None: none.

    Raises:
        ModelError: unknown generator or executor, a number outside its limit, a store of
            another sweep, or an unusable Dask address.
    """
    from gaitsim.app import outputs
    from gaitsim.app import progress as display

    if generator not in GENERATORS:
        raise ModelError(f"unknown sweep generator {generator!r}; available: {sorted(GENERATORS)}")
    if executor not in EXECUTORS:
        raise ModelError(f"--executor must be one of {list(EXECUTORS)}, got {executor!r}")
    _validate_points(generator, chains)
    out = Path(out)
    store = _store(out)
    outputs.check_outputs({"-o/--output": out}, folders={"-o/--output (its points)": store})
    plan = {"generator": generator, "chains": [list(c) for c in chains]}
    _check_plan(store, plan, resume)
    client = cluster = None
    if executor == "dask":
        client, cluster = _dask_client(address)  # refused before the store is made
    store.mkdir(parents=True, exist_ok=True)
    with atomic_path(store / PLAN) as tmp:
        tmp.write_text(jsonio.dumps(plan, indent=None))
    results: dict[int, list[dict[str, Any]]] = {}
    total = sum(len(c) for c in chains)
    bar = display.bar(total, f"sweep {generator}", unit="point") if progress else None

    def finish(i: int, records: list[dict[str, Any]]) -> None:
        results[i] = records
        _write_csv(out, [r for j in sorted(results) for r in results[j]])
        if bar is not None and executor != "serial":
            bar.update(len(records))

    args = [(generator, list(chain), str(store), resume) for chain in chains]
    limit = point_time_limit
    try:
        if executor == "serial":
            tick = (lambda: bar.update(1)) if bar is not None else None
            for i, a in enumerate(args):
                finish(i, run_chain(*a, on_point=tick, time_limit=limit))
        elif executor == "local":
            _run_local([(*a, None, limit) for a in args], workers, finish)
        else:
            _run_dask(client, args, finish)
    finally:
        if bar is not None:
            bar.close()
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    if not chains:
        _write_csv(out, [])
    return [_flat(r) for i in sorted(results) for r in results[i]]


def _ignore_sigint() -> None:
    """Worker initialiser: Ctrl-C reaches the parent, which terminates the workers."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_local(args: list[tuple], workers: int | None, finish: Callable) -> None:
    import concurrent.futures

    pool = concurrent.futures.ProcessPoolExecutor(
        max_workers=min(workers or os.cpu_count() or 1, max(len(args), 1)),
        initializer=_ignore_sigint,
    )
    try:
        futures = {pool.submit(run_chain, *a): i for i, a in enumerate(args)}
        for fut in concurrent.futures.as_completed(futures):
            finish(futures[fut], fut.result())
    except BaseException:
        # Ctrl-C or a failure: stop now, not after the running chains (shutdown would wait)
        processes = list(getattr(pool, "_processes", {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in processes:
            proc.terminate()
        for proc in processes:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.kill()
        raise
    pool.shutdown(wait=True)


def _run_dask(client: Any, args: list[tuple], finish: Callable) -> None:
    from dask.distributed import as_completed

    futures = {client.submit(run_chain, *a, pure=False): i for i, a in enumerate(args)}
    try:
        for fut in as_completed(list(futures)):
            finish(futures[fut], fut.result())
    except BaseException:
        client.cancel(list(futures), force=True)
        raise
