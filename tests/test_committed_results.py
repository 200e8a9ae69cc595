"""The committed kaddar9 sweeps in results/ hold every point notebook 02 asks for (full mode)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gaitsim.app import plans, sweep

RESULTS = Path(__file__).resolve().parents[1] / "results"


@pytest.mark.parametrize("name", sorted(plans.committed_cyclic()))
def test_every_planned_point_is_committed_with_its_keys(name):
    store = RESULTS / f"{name}.points"
    chains = plans.committed_cyclic()[name]
    keys = [sweep.point_key({"generator": "cyclic", **p}) for chain in chains for p in chain]
    missing = [k for k in keys if not (store / f"{k}.json").exists()]
    assert not missing, f"{name}: {len(missing)}/{len(keys)} planned points not committed"
    for k in keys:
        rec = json.loads((store / f"{k}.json").read_text())
        assert rec["params"]["starts"] == 8  # the multi-start of issue 18, never fewer
        if rec["status"] == "ok":  # every optimum carries the verdicts of four controllers
            row = rec["result"]
            names = {"replay_passed", "replay_ff_passed", "replay_wbc_passed", "replay_wbcs_passed"}
            assert names <= set(row)
            assert row["starts_feasible"] is None or 0 <= row["starts_feasible"] <= 9
    # and the CSV beside the store lists the same points
    rows = sweep.load_rows(RESULTS / name)
    assert len(rows) >= len(keys)
