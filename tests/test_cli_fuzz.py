"""CLI fuzz: every option of every command crossed with hostile numbers and output paths.

Every run must exit 2 (bad input) with one line and no traceback, before any work starts: an
option value that its `gaitsim.limits` rule refuses is refused with a good output path, and any
value at all (also an admissible one) is refused when the output path is unusable, which the
commands check before their work. So the table runs in-process in seconds; a few cases also run
through ``python -m gaitsim`` with a timeout.
"""

import argparse
import io
import subprocess
import sys

import pytest
from gait_examples import minimal_gait

from gaitsim.app import cli

VALUES = ["nan", "inf", "-inf", "0", "-1", "1e300", "0:1e12:1e-6", "1e-300:1e300:1"]
OUTPUT_OPTION = {"validate": "--out"}
SKIP = {("models",), ("bench",), ("demo",), ("inspect",)}  # no number and no output option


def _leaves(parser, path=()):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _leaves(sub, (*path, name))
            return
    yield path, parser


LEAVES = [(p, parser) for p, parser in _leaves(cli._build_parser()) if p not in SKIP]


def _options(parser):
    """The options that take a value (store actions with an option string)."""
    for action in parser._actions:
        if (
            action.option_strings
            and action.nargs is None
            and isinstance(action, argparse._StoreAction | argparse._AppendAction)
        ):
            yield action


CASES = [
    (path, action.option_strings[-1], value)
    for path, parser in LEAVES
    for action in _options(parser)
    if action.dest not in ("output", "out")  # the output itself: test_output_path_cases
    for value in VALUES
]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("fuzz")
    gait = minimal_gait().save(root / "g.npz")
    folder = root / "adir.csv"
    folder.mkdir()
    afile = root / "afile.txt"
    afile.write_text("x")
    return {"gait": gait, "dir": folder, "file": afile, "root": root}


@pytest.fixture(autouse=True)
def _in_a_temporary_folder(files, monkeypatch):
    monkeypatch.chdir(files["root"])  # nothing lands in the repository, whatever happens


def _argv(path, option, value, out, files):
    argv = list(path)
    if path[0] in ("validate", "robustness", "import"):
        argv.append(str(files["gait"]))
    if path[0] == "import":
        argv += ["--model", "roussel4"]
    out_option = OUTPUT_OPTION.get(path[0], "-o")
    if option not in ("-o", "--output", "--out"):
        argv += [out_option, str(out)]
    return [*argv, f"{option}={value}"]


def _run(argv, capsys):
    code = cli.main(argv, out=io.StringIO())
    err = capsys.readouterr().err
    return code, err


def _one_line_exit_2(argv, code, err):
    assert code == 2, (argv, err)
    assert "Traceback" not in err, (argv, err)
    assert len(err.strip().splitlines()) == 1, (argv, err)


@pytest.mark.parametrize("path, option, value", CASES, ids=lambda v: str(v).replace(" ", "_"))
def test_hostile_value_with_an_unusable_output_exits_2_before_work(
    path, option, value, files, capsys
):
    """Whatever the value, an output that is a directory (or a file's child) is refused first."""
    out = files["dir"] if path[0] != "validate" else files["file"]
    argv = _argv(path, option, value, out, files)
    code, err = _run(argv, capsys)
    _one_line_exit_2(argv, code, err)


def _type_refuses(parser, option, value) -> bool:
    action = next(a for a in parser._actions if option in a.option_strings)
    if action.type is None or action.type in (int, float):
        return False
    try:
        action.type(value)
    except argparse.ArgumentTypeError:
        return True
    return False


REFUSED = [c for c in CASES if _type_refuses(dict(LEAVES)[c[0]], c[1], c[2])]


@pytest.mark.parametrize("path, option, value", REFUSED, ids=lambda v: str(v).replace(" ", "_"))
def test_a_value_its_limit_refuses_is_refused_with_a_good_output(
    path, option, value, files, capsys
):
    out = files["root"] / ("out" if path[0] == "validate" else "out.x")
    argv = _argv(path, option, value, out, files)
    code, err = _run(argv, capsys)
    _one_line_exit_2(argv, code, err)
    assert option in err, err
    assert not out.exists()


@pytest.mark.parametrize("kind", ["dir", "under-file", "proc"], ids=lambda k: f"output-{k}")
@pytest.mark.parametrize("path", [p for p, _ in LEAVES], ids=lambda p: " ".join(p))
def test_output_path_cases(path, kind, files, capsys):
    if kind == "dir":
        out = files["dir"] if path[0] != "validate" else files["file"]
    elif kind == "under-file":
        out = files["file"] / "x.out"
    else:
        out = "/proc/gaitsim-fuzz/x.out"
    argv = list(path)
    if path[0] in ("validate", "robustness", "import"):
        argv.append(str(files["gait"]))
    if path[0] == "import":
        argv += ["--model", "roussel4"]
    argv += [OUTPUT_OPTION.get(path[0], "-o"), str(out)]
    code, err = _run(argv, capsys)
    _one_line_exit_2(argv, code, err)


def test_the_table_covers_every_command():
    names = {p[0] for p, _ in LEAVES}
    assert names >= {
        "generate",
        "sweep",
        "robustness",
        "validate",
        "compare-methods",
        "generate-roussel",
        "import",
    }
    assert len(CASES) > 500 and len(REFUSED) > 300


@pytest.mark.parametrize(
    "argv",
    [
        ["generate", "ballistic", "--T", "inf"],
        ["sweep", "ballistic", "--arm-amplitude", "0:1e12:1e-3"],
        ["robustness", "GAIT", "--push-step", "100", "--steps", "2"],
        ["validate", "GAIT", "--out", "FILE"],
        ["sweep", "arm-period", "--executor", "dask", "--address", "garbage"],
    ],
    ids=lambda a: " ".join(a),
)
def test_a_few_through_python_m_gaitsim(argv, files):
    argv = [
        str(files["gait"]) if a == "GAIT" else str(files["file"]) if a == "FILE" else a
        for a in argv
    ]
    res = subprocess.run(
        [sys.executable, "-m", "gaitsim", *argv],
        cwd=files["root"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    _one_line_exit_2(argv, res.returncode, res.stderr)


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "-1", "x"])
def test_the_global_time_limit_refuses_hostile_values(value, files, capsys):
    argv = [f"--time-limit={value}", "generate", "ballistic", "-o", str(files["root"] / "t.npz")]
    code, err = _run(argv, capsys)
    _one_line_exit_2(argv, code, err)
    assert "--time-limit" in err
