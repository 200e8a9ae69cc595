"""The repository is self-contained: no tracked file points outside it, and each model card
carries its own parameter table.

Model card format (``mjcf/<model>/README.md``): the first Markdown table after the heading
``## Parameters`` whose header row has the columns ``symbol | value | unit | source | meaning``
(aoustin7 adds a ``set`` column: ``all`` or a parameter set) is the model's parameter table, one
row per `gaitsim.params.Param` plus the row ``g`` (`gaitsim.params.GRAVITY`). ``symbol`` and
``unit`` are the code's strings, ``value`` is a plain decimal equal to ``Param.value``, and
``source`` starts with ``[P``, ``[D`` or ``[C``, the first letter of ``Param.source``.
"""

import math
import re
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from gaitsim import params

ROOT = Path(__file__).resolve().parents[1]
MODELS = ("aoustin7", "kaddar9", "roussel4")

# Built from pieces so that this file does not match itself.
_SIBLING = "shared"
FORBIDDEN = tuple(
    f"{_SIBLING}/{name}" for name in ("MODELS", "DESIGN", "STACK", "STYLE", "papers")
) + ("../" + _SIBLING,)
# Notes that live beside the checkout, not in it: naming them at all points outside.
OUTSIDE_NOTES = tuple(f"{name}.md" for name in ("MODELS", "DESIGN", "STACK", "STYLE"))

COLUMNS = ("symbol", "value", "unit", "source", "meaning")
_NUMBER = re.compile(r"\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")
# MJCF elements that only set up rendering; everything else must be in the card.
_DISPLAY_ELEMENTS = {"visual", "asset", "camera", "light", "statistic"}
_DISPLAY_ATTRIBUTES = {"rgba", "group"}


def _tracked_files() -> list[Path]:
    try:
        out = subprocess.run(
            ["git", "-C", str(ROOT), "ls-files", "-z"], capture_output=True, check=True
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [ROOT / name for name in out.decode().split("\0") if name]


def _tracked_texts() -> dict[str, str]:
    texts = {}
    for path in _tracked_files():
        if not path.is_file():  # deleted in the work tree, not yet committed
            continue
        data = path.read_bytes()
        if b"\0" in data:  # binary
            continue
        texts[path.relative_to(ROOT).as_posix()] = data.decode("utf-8", errors="replace")
    return texts


def test_no_tracked_file_points_outside_the_repository():
    texts = _tracked_texts()
    assert "README.md" in texts and "gaitsim/params.py" in texts
    tracked_names = {Path(name).name for name in texts}
    outside = FORBIDDEN + tuple(n for n in OUTSIDE_NOTES if n not in tracked_names)
    hits = [
        f"{name}:{i}: {needle}"
        for name, text in texts.items()
        for i, line in enumerate(text.splitlines(), 1)
        for needle in outside
        if needle in line
    ]
    assert not hits, "references to files outside the repository:\n" + "\n".join(hits)


def _card(model: str) -> str:
    return (ROOT / "mjcf" / model / "README.md").read_text(encoding="utf-8")


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def card_parameter_table(model: str) -> list[dict[str, str]]:
    """Rows of the card's parameter table, each a dict keyed by the header's column names."""
    text = _card(model)
    assert "\n## Parameters\n" in text, f"{model}: no '## Parameters' section"
    section = text.split("\n## Parameters\n", 1)[1].split("\n## ", 1)[0]
    lines = section.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("|") and set(COLUMNS) <= set(_cells(line)):
            header = _cells(line)
            assert set(_cells(lines[i + 1])) <= {"---"}, f"{model}: no separator row"
            rows = []
            for row in lines[i + 2 :]:
                if not row.startswith("|"):
                    break
                cells = _cells(row)
                assert len(cells) == len(header), f"{model}: bad row {row!r}"
                rows.append(dict(zip(header, cells, strict=True)))
            return rows
    raise AssertionError(f"{model}: no table with columns {' | '.join(COLUMNS)}")


def _expected(model: str) -> dict[tuple[str, str], params.Param]:
    gravity = params.Param("g", params.GRAVITY, "m/s^2", "gravitational acceleration", "C")
    if model == "aoustin7":
        rows = {("all", s): p for s, p in params.AOUSTIN7_COMMON.items()}
        for name, values in params.AOUSTIN7_SETS.items():
            rows |= {(name, s): p for s, p in values.items()}
    else:
        rows = {
            ("all", s): p
            for s, p in {"kaddar9": params.KADDAR9, "roussel4": params.ROUSSEL4}[model].items()
        }
    rows[("all", "g")] = gravity
    return rows


@pytest.mark.parametrize("model", MODELS)
def test_card_parameter_table_matches_params(model):
    expected = _expected(model)
    table = card_parameter_table(model)
    found = {}
    for row in table:
        key = (row.get("set", "all"), row["symbol"])
        assert key not in found, f"{model}: {key} listed twice"
        found[key] = row
    assert set(found) == set(expected), (
        f"{model}: missing {sorted(set(expected) - set(found))}, "
        f"extra {sorted(set(found) - set(expected))}"
    )
    for key, p in expected.items():
        row = found[key]
        value = float(row["value"])  # a plain decimal, not prose
        assert math.isclose(value, p.value, rel_tol=1e-12, abs_tol=0.0), (key, value, p.value)
        assert row["unit"] == p.unit, (key, row["unit"], p.unit)
        tag = re.match(r"\[([PDC])", row["source"])
        assert tag and tag.group(1) == p.source[0], (key, row["source"], p.source)
        assert row["meaning"], key


def _mjcf_numbers(path: Path) -> set[float]:
    numbers: set[float] = set()

    def walk(element: ET.Element) -> None:
        if element.tag in _DISPLAY_ELEMENTS:
            return
        for attribute, text in element.attrib.items():
            if attribute in _DISPLAY_ATTRIBUTES:
                continue
            for token in text.split():
                try:
                    numbers.add(abs(float(token)))
                except ValueError:
                    pass
        for child in element:
            walk(child)

    walk(ET.parse(path).getroot())
    return numbers


@pytest.mark.parametrize("model", MODELS)
def test_card_lists_every_number_of_the_mjcf(model):
    card = {float(m) for m in _NUMBER.findall(_card(model))}
    folder = ROOT / "mjcf" / model
    for xml in (f"{model}.xml", "scene.xml"):
        missing = sorted(
            x
            for x in _mjcf_numbers(folder / xml)
            if not any(math.isclose(x, c, rel_tol=1e-9, abs_tol=1e-15) for c in card)
        )
        assert not missing, f"{model}/{xml}: numbers not in the model card: {missing}"
