"""Shared fixtures. MUJOCO_GL must be set before mujoco or dm_control is imported."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

from gaitsim import models  # noqa: E402

REPO = Path(__file__).resolve().parent.parent

# every registered model variant the tests sweep, with a readable id
VARIANTS = [
    ("aoustin7", {"params_set": "winter"}),
    ("aoustin7", {"params_set": "printed"}),
    ("aoustin7", {"params_set": "decimal"}),
    ("kaddar9", {"arms": "active"}),
    ("kaddar9", {"arms": "bound"}),
    ("kaddar9", {"arms": "passive"}),
    ("kaddar9", {"arms": "active", "k": 4.8}),
    ("kaddar9", {"arms": "passive", "k": 4.8}),
    ("roussel4", {}),
]


def variant_id(case) -> str:
    name, variant = case
    return name + "".join(f"-{k}={v}" for k, v in variant.items())


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False, help="run slow sweeps")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--runslow"):
        return
    skip_slow = pytest.mark.skip(reason="slow sweep: run with --runslow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip_slow)


@pytest.fixture(params=VARIANTS, ids=[variant_id(c) for c in VARIANTS])
def biped(request) -> models.Biped:
    name, variant = request.param
    return models.load_model(name, **variant)


@pytest.fixture(scope="session")
def ballistic_gait():
    """The paper's case (aoustin7 winter, L = 0.45 m, T = 0.5 s, a = 36.8 deg) at the model's mu."""
    import numpy as np

    from gaitsim.gaits import aoustin

    return aoustin.generate_ballistic(
        L=0.45, T=0.5, arm_amplitude=float(np.radians(36.8)), mu=1.0, starts=16
    )


@pytest.fixture(scope="session")
def replay_10(ballistic_gait):
    """Ten chained steps of the ballistic gait under the ideal reset."""
    import replay

    return replay.replay(ballistic_gait.trajectory, steps=10)


@pytest.fixture(scope="session")
def committed_x():
    """A function (arms, speed) -> the optimisation variables of a committed kaddar9
    speed-sweep optimum (8 starts), read from its point in ``results/``."""
    import json

    import numpy as np

    from gaitsim.app import sweep

    store = REPO / "results" / "kaddar9_cyclic_speed.csv.points"

    def load(arms: str, speed: float) -> np.ndarray:
        params = {
            "generator": "cyclic", "arm_limit_deg": 60.0, "arms": arms, "k": 0.0,
            "maxiter": 200, "mu": 0.7, "replay_steps": 10, "speed": speed, "starts": 8,
        }  # fmt: skip
        rec = json.loads((store / f"{sweep.point_key(params)}.json").read_text())
        return np.array(rec["state"]["x"])

    return load


@pytest.fixture(scope="session")
def committed_optimum(committed_x):
    """A function (arms, speed) -> a committed kaddar9 speed-sweep optimum (8 starts) as a
    trajectory, rebuilt from its point's optimisation variables (cached per arms and speed)."""
    import functools

    from gaitsim.gaits import cyclic

    @functools.cache
    def load(arms: str, speed: float):
        problem = cyclic.problem_for(arms, speed=speed, k=0.0)
        gait = cyclic.optimize(problem, committed_x(arms, speed), maxiter=0)
        return gait.trajectory(refine=10)

    return load
