"""The gaitsim version, from the installed package metadata (`importlib.metadata`).

In a module of its own so that any module can read it without an import cycle.
"""

from importlib import metadata as _metadata

try:
    __version__ = _metadata.version("gaitsim")
except _metadata.PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"


def versions() -> dict[str, str]:
    """The versions a result depends on: gaitsim (package metadata) and MuJoCo."""
    import mujoco

    return {"gaitsim": __version__, "mujoco": mujoco.__version__}
