"""Every notebook executes top to bottom in quick mode, shows its figures inline and leaves no
file behind; notebooks are stored without outputs."""

import os
import subprocess

import nbformat
import pytest
from conftest import REPO
from nbclient import NotebookClient

NOTEBOOKS = sorted((REPO / "notebooks").glob("*.ipynb"))


def test_there_are_notebooks():
    assert NOTEBOOKS


def _untracked_and_ignored() -> set[str]:
    """Every file git does not track in the repository (ignored ones included), caches aside."""
    out = subprocess.run(
        ["git", "status", "--porcelain", "--ignored", "--untracked-files=all"],
        cwd=REPO, capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    paths = {line[3:] for line in out.splitlines() if line[:2] in ("??", "!!")}
    return {p for p in paths if "__pycache__" not in p and not p.startswith(".venv/")}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_executes_in_quick_mode(path, monkeypatch, tmp_path):
    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert not cell.get("outputs"), f"{path.name} is stored with outputs"
            assert 'matplotlib.use("Agg")' not in cell.source, f"{path.name} forces Agg"
    temp = tmp_path / "tmp"
    temp.mkdir()
    monkeypatch.setenv("GAITSIM_QUICK", "1")
    monkeypatch.setenv("MUJOCO_GL", os.environ.get("MUJOCO_GL", "egl"))
    monkeypatch.setenv("TMPDIR", str(temp))  # the kernel's temporary folder, checked below
    monkeypatch.delenv("MPLBACKEND", raising=False)  # the kernel's inline backend, as in Jupyter
    before = _untracked_and_ignored()
    client = NotebookClient(
        nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(REPO)}}
    )
    client.execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    assert any(o.output_type == "stream" for o in outputs)
    figures = [o for o in outputs if "image/png" in o.get("data", {})]
    assert figures, f"{path.name} shows no figure inline (no image/png output)"
    left_in_temp = sorted(str(p.relative_to(temp)) for p in temp.rglob("*"))
    assert not left_in_temp, f"{path.name} left temporary files: {left_in_temp}"
    left_in_repo = sorted(_untracked_and_ignored() - before)
    assert not left_in_repo, f"{path.name} left files in the repository: {left_in_repo}"
