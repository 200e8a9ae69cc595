"""Repository and model-folder layout (menagerie style) and MJCF house style."""

import re
import xml.etree.ElementTree as ET

import pytest
from conftest import REPO

MODEL_DIRS = sorted(
    p for p in (REPO / "mjcf").iterdir() if p.is_dir() and not p.name.startswith("_")
)


def test_repository_files_exist():
    for rel in [
        "pyproject.toml",
        "README.md",
        "CHANGELOG.md",
        "Makefile",
        ".ci/run",
        "gaitsim/__init__.py",
        "replay/__init__.py",
        "tests",
        "notebooks",
        "mjcf",
    ]:
        assert (REPO / rel).exists(), f"missing {rel} at the repository root"


def test_three_models_present():
    assert [p.name for p in MODEL_DIRS] == ["aoustin7", "kaddar9", "roussel4"]


@pytest.mark.parametrize("folder", MODEL_DIRS, ids=lambda p: p.name)
def test_model_folder_layout(folder):
    for fname in [f"{folder.name}.xml", "scene.xml", "README.md", "CHANGELOG.md"]:
        assert (folder / fname).is_file(), f"mjcf/{folder.name} lacks {fname}"


@pytest.mark.parametrize("folder", MODEL_DIRS, ids=lambda p: p.name)
def test_mjcf_house_style(folder):
    text = (folder / f"{folder.name}.xml").read_text()
    root = ET.fromstring(text)
    assert root.tag == "mujoco" and root.get("model") == folder.name
    order = [
        "compiler",
        "option",
        "default",
        "asset",
        "worldbody",
        "contact",
        "actuator",
        "sensor",
        "keyframe",
    ]
    tags = [c.tag for c in root if isinstance(c.tag, str)]
    ranks = [order.index(t) for t in tags]
    assert ranks == sorted(ranks), f"{folder.name}.xml sections out of order: {tags}"
    compiler = root.find("compiler")
    assert compiler.get("angle") == "radian" and compiler.get("autolimits") == "true"
    # a root default class named after the model with visual and collision classes
    top = root.find("default/default")
    assert top.get("class") == folder.name
    classes = {d.get("class") for d in top.iter("default")}
    assert {"visual", "collision", "free"} <= classes
    # 2-space indentation, no tabs
    for i, line in enumerate(text.splitlines(), 1):
        assert "\t" not in line, f"tab on line {i}"
        indent = len(line) - len(line.lstrip(" "))
        if line.lstrip().startswith("<"):
            assert indent % 2 == 0, f"{folder.name}.xml line {i}: odd indentation"
    # scene includes the robot and nothing else defines the robot
    scene = ET.fromstring((folder / "scene.xml").read_text())
    assert scene.find("include").get("file") == f"{folder.name}.xml"


def test_model_cards_name_sources():
    for folder in MODEL_DIRS:
        card = (folder / "README.md").read_text()
        assert re.search(r"MuJoCo", card) and "[P" in card and "[C" in card, (
            f"{folder.name} card lacks sources"
        )
