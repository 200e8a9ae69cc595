"""Registry errors and the ``gaitsim models`` command."""

import io
import subprocess
import sys

import pytest

from gaitsim import models
from gaitsim.app import cli
from gaitsim.errors import GaitsimError, ModelError


def test_unknown_model_lists_available():
    with pytest.raises(
        ModelError,
        match=r"unknown model 'hydroid'; available: \['aoustin7', 'kaddar9', 'roussel4'\]",
    ):
        models.load_model("hydroid")


def test_unknown_variant_values():
    with pytest.raises(
        ModelError,
        match=r"unknown params_set 'metric' for 'aoustin7'; "
        r"available: \['winter', 'printed', 'decimal'\]",
    ):
        models.load_model("aoustin7", params_set="metric")
    with pytest.raises(
        ModelError,
        match=r"unknown variant option 'arms' for 'aoustin7'; available: \['params_set'\]",
    ):
        models.load_model("aoustin7", arms="bound")
    with pytest.raises(
        ModelError,
        match=r"unknown arms 'free' for 'kaddar9'; available: \['active', 'bound', 'passive'\]",
    ):
        models.load_model("kaddar9", arms="free")
    with pytest.raises(ModelError, match=r"shoulder spring k needs shoulder joints"):
        models.load_model("kaddar9", arms="bound", k=4.8)
    with pytest.raises(ModelError, match=r"k must be a finite value >= 0 N\*m/rad, got -1.0"):
        models.load_model("kaddar9", k=-1)
    with pytest.raises(
        ModelError, match=r"variant option k of 'kaddar9' must be a number, got 'stiff'"
    ):
        models.load_model("kaddar9", k="stiff")
    assert issubclass(ModelError, GaitsimError) and issubclass(ModelError, ValueError)


def test_models_are_fresh_objects():
    a, b = models.load_model("aoustin7"), models.load_model("aoustin7")
    a.model.body_mass[1] = 0.0
    assert b.model.body_mass[1] == pytest.approx(41.1)


def test_models_command_lists_every_model_and_variant():
    out = io.StringIO()
    assert cli.main(["models"], out=out) == 0
    text = out.getvalue()
    for token in [
        "aoustin7",
        "kaddar9",
        "roussel4",
        "params_set=winter",
        "params_set=printed",
        "params_set=decimal",
        "arms=active",
        "arms=bound",
        "arms=passive",
        "75.00",
        "50.40",
        "45.05",
        "1.532",
        "1.391",
    ]:
        assert token in text, token


def test_models_show_prints_the_parameter_table():
    out = io.StringIO()
    assert cli.main(["models", "show", "aoustin7", "--variant", "params_set=printed"], out=out) == 0
    text = out.getvalue()
    assert "B3" in text and "11.3" in text and "P II-C" in text and "50.4000 kg" in text
    assert "1.9337 s" in text


def _run_cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "gaitsim", *args], capture_output=True, text=True, timeout=120
    )


def test_cli_bad_input_exits_2_with_one_line():
    res = _run_cli("models", "show", "nope")
    assert res.returncode == 2
    assert res.stderr.strip().splitlines() == [
        "gaitsim: error: unknown model 'nope'; available: ['aoustin7', 'kaddar9', 'roussel4']"
    ]
    assert "Traceback" not in res.stderr
    res = _run_cli("models", "show", "kaddar9", "--variant", "arms")
    assert (
        res.returncode == 2
        and res.stderr.strip() == "gaitsim: error: --variant must be KEY=VALUE, got 'arms'"
    )
