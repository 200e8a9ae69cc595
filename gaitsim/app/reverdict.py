"""Redo the checks and physics verdicts of a stored cyclic sweep, keeping its optima.

``gaitsim sweep reverdict OUT.csv``: every stored point of the sweep (``OUT.csv.points/``, in
the order of its ``sweep.json`` plan) is rebuilt from its stored optimum (``state["x"]``,
evaluated, not re-optimised), re-checked on the fine grid and replayed under the three
controllers with the current code (`gaitsim.app.sweep.cyclic_verdicts`); the point is rewritten
atomically and the CSV rebuilt. For a change of the checks or the controllers that leaves the
optimiser alone: what the current code says of the same optima, at a fraction of the cost.
"""

from __future__ import annotations

import concurrent.futures
import functools
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gaitsim.errors import ModelError

__all__ = ["point_trajectory", "reverdict_point", "reverdict_sweep"]


def point_trajectory(record: dict[str, Any]):
    """The fine-grid `GaitTrajectory` of a stored cyclic point's optimum.

    The stored variables (``state["x"]``) are evaluated, not re-optimised; the trajectory's
    provenance holds its fine-grid check.
    """
    import numpy as np

    from gaitsim.app import sweep
    from gaitsim.gaits import cyclic

    p = record["params"]
    gait = cyclic.optimize(
        sweep.cyclic_problem(p), np.asarray(record["state"]["x"], float), maxiter=0
    )
    return gait.trajectory(refine=int(p.get("refine", 10)))


def reverdict_point(
    record: dict[str, Any], controllers: Sequence[str] | None = None
) -> dict[str, Any]:
    """A stored cyclic point's record with its fine-grid check and replay verdicts redone.

    ``controllers``: only those controllers' verdicts (`gaitsim.app.sweep.VERDICT_PREFIXES`);
    None: all.
    """
    from gaitsim.app import sweep

    p, state = record["params"], record.get("state") or {}
    if record.get("status") != "ok" or not state.get("x"):
        return record
    traj = point_trajectory(record)
    row = dict(record["result"])
    row["fine_check_passed"] = bool(traj.provenance.solver["fine_check"]["passed"])
    row.update(sweep.cyclic_verdicts(traj, int(p.get("replay_steps", 10)), controllers))
    return {**record, "result": row}


def _redo(path: str, controllers: Sequence[str] | None = None) -> str:
    from gaitsim.app import sweep

    rec = json.loads(Path(path).read_text())
    sweep.write_point(Path(path).parent, reverdict_point(rec, controllers))
    return path


def reverdict_sweep(
    out: str | Path, *, workers: int = 1, controllers: Sequence[str] | None = None
) -> list[dict[str, Any]]:
    """Redoes every stored point of the cyclic sweep ``out``; returns the rebuilt rows.

    ``controllers``: only those controllers' verdicts (None: all four).
    """
    from gaitsim.app import sweep

    out = Path(out)
    store = out.with_name(out.name + ".points")
    try:
        plan = json.loads((store / sweep.PLAN).read_text())
    except (OSError, ValueError):
        raise ModelError(f"{out}: no sweep store with its plan at {store}") from None
    if plan.get("generator") != "cyclic":
        raise ModelError(f"{out}: reverdict redoes cyclic sweeps, got {plan.get('generator')!r}")
    keys = [
        sweep.point_key({"generator": "cyclic", **p}) for chain in plan["chains"] for p in chain
    ]
    paths = [str(store / f"{k}.json") for k in keys if (store / f"{k}.json").exists()]
    redo = functools.partial(_redo, controllers=controllers)
    if workers <= 1:
        for p in paths:
            redo(p)
    else:
        with concurrent.futures.ProcessPoolExecutor(workers) as pool:
            list(pool.map(redo, paths))
    return sweep.run_sweep(
        "cyclic", plan["chains"], out=out, executor="serial", resume=True, progress=False
    )
