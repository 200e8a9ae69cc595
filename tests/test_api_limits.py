"""The generators' Python API refuses the numbers the CLI refuses (`gaitsim.limits`), up front."""

import math
import re

import numpy as np
import pytest

from gaitsim import limits
from gaitsim.gaits import aoustin, cyclic, roussel


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"L": math.nan}, "L must be"),
        ({"L": 2.0}, "L must be"),
        ({"T": 0.0}, "T must be"),
        ({"T": math.inf}, "T must be"),
        ({"arm_amplitude": 1e6}, "arm_amplitude (deg) must be"),
        ({"arm_amplitude": math.nan}, "arm_amplitude (deg) must be"),
        ({"mu": -1.0}, "mu must be"),
        ({"starts": 0}, "starts must be"),
    ],
)
def test_generate_ballistic_refuses_before_any_integration(kwargs, field):
    with pytest.raises(limits.LimitError, match=re.escape(field)):
        aoustin.generate_ballistic(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"step": 100.0}, "Problem.step must be"),
        ({"period": 1e300}, "Problem.period must be"),
    ],
)
def test_roussel_problem_refuses_what_the_cli_refuses(kwargs, field):
    with pytest.raises(limits.LimitError, match=field):
        roussel.Problem(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"speed": 1e300}, "speed must be"),
        ({"speed": math.nan}, "speed must be"),
        ({"speed": 1.0, "k": -1.0}, "k must be"),
        ({"speed": 1.0, "mu": math.inf}, "mu must be"),
    ],
)
def test_cyclic_problem_refuses_what_the_cli_refuses(kwargs, field):
    with pytest.raises(limits.LimitError, match=field):
        cyclic.problem_for("active", **kwargs)


def test_the_demo_numbers_are_admitted():
    a = float(np.degrees(np.radians(36.8)))
    assert limits.check("arm_amplitude_deg", a) == a
    assert limits.check("L", 0.45) == 0.45
