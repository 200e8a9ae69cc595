"""Packaging: every imported package is declared, ranges in the metadata, exact versions in
constraints.txt, the SPDX license with its LICENSE file, and mediapy finding ffmpeg."""

import ast
import os
import re
import subprocess
import sys
import tomllib
from importlib import metadata

import imageio_ffmpeg
from conftest import REPO

PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())
PROJECT = PYPROJECT["project"]


def _name(requirement: str) -> str:
    """The normalised distribution name of a requirement string."""
    return re.sub(r"[-_.]+", "-", re.match(r"[A-Za-z0-9_.\-]+", requirement).group()).lower()


def _imported_top_level(folder: str) -> set[str]:
    names = set()
    for path in (REPO / folder).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return names


def test_every_imported_package_is_declared():
    declared = {_name(r) for r in PROJECT["dependencies"]}
    for extra in PROJECT["optional-dependencies"].values():
        declared |= {_name(r) for r in extra}
    providers = metadata.packages_distributions()
    missing = []
    for module in sorted(_imported_top_level("gaitsim") | _imported_top_level("replay")):
        if module in sys.stdlib_module_names or module in ("gaitsim", "replay"):
            continue
        # an optional package that is not installed here (dask_jobqueue) goes by its own name
        dists = {_name(d) for d in providers.get(module, [module])}
        if not dists & declared:
            missing.append((module, sorted(dists)))
    assert not missing, f"imported but not declared in pyproject.toml: {missing}"


def test_every_package_the_tests_import_is_in_the_test_extra():
    declared = {_name(r) for r in PROJECT["dependencies"]}
    declared |= {_name(r) for r in PROJECT["optional-dependencies"]["test"]}
    providers = metadata.packages_distributions()
    # the packages themselves and the tests' own helper modules (tests/*.py)
    local = {"gaitsim", "replay"} | {f.stem for f in (REPO / "tests").glob("*.py")}
    missing = [
        module
        for module in sorted(_imported_top_level("tests") - local)
        if module not in sys.stdlib_module_names
        and not {_name(d) for d in providers.get(module, [module])} & declared
    ]
    assert not missing, f"imported by the tests but not in the test extra: {missing}"


def test_metadata_has_ranges_and_constraints_pin_them():
    pins = {}
    for line in (REPO / "constraints.txt").read_text().splitlines():
        if line and not line.startswith("#"):
            name, version = line.split("==")
            pins[_name(name)] = version
    assert "gaitsim" not in pins
    for requirement in PROJECT["dependencies"]:
        assert "==" not in requirement, f"exact pin in the metadata: {requirement}"
        assert _name(requirement) in pins, f"{requirement} has no exact version in constraints"
    for extra in ("test",):
        for requirement in PROJECT["optional-dependencies"][extra]:
            assert _name(requirement) in pins, f"{requirement} has no version in constraints"


def test_makefile_installs_with_the_constraints():
    makefile = (REPO / "Makefile").read_text()
    assert "pip install -c constraints.txt -e '.[test]'" in makefile


def test_spdx_license_and_license_file():
    assert PROJECT["license"] == "Apache-2.0"
    assert PROJECT["license-files"] == ["LICENSE"]
    text = (REPO / "LICENSE").read_text()
    assert "Apache License" in text and "Version 2.0, January 2004" in text
    assert "END OF TERMS AND CONDITIONS" in text
    build = PYPROJECT["build-system"]["requires"]
    assert any(re.fullmatch(r"setuptools>=(\d+)", r) and int(r.split(">=")[1]) >= 77 for r in build)


def test_every_mjcf_folder_is_a_listed_package():
    packages = set(PYPROJECT["tool"]["setuptools"]["packages"])
    data = PYPROJECT["tool"]["setuptools"]["package-data"]
    for folder in sorted(p for p in (REPO / "mjcf").iterdir() if p.is_dir()):
        package = f"gaitsim._mjcf.{folder.name}"
        assert package in packages, f"{package} is not listed (setuptools warns)"
        assert "*.xml" in data[package]


def test_mediapy_reads_a_video_in_a_fresh_session(tmp_path):
    """No system ffmpeg on PATH, the renderer never ran: `import replay` is enough."""
    video = tmp_path / "t.mp4"
    subprocess.run(
        [imageio_ffmpeg.get_ffmpeg_exe(), "-loglevel", "error", "-f", "lavfi", "-i",
         "testsrc=size=64x48:rate=10", "-t", "1", "-pix_fmt", "yuv420p", str(video)],
        check=True,
    )  # fmt: skip
    env = dict(os.environ, PATH=str(tmp_path))  # nothing called ffmpeg on the PATH
    code = f"import replay, mediapy; print(mediapy.read_video({str(video)!r}).shape)"
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "(10, 48, 64, 3)"
