"""gaitsim: MuJoCo simulation and validation of optimised biped walking gaits."""

from importlib import metadata as _metadata

from gaitsim.coordinates import PaperCoordinates
from gaitsim.errors import GaitsimError, ModelError, PhysicsDivergenceError, TrajectoryError
from gaitsim.models import Biped, load_model, model_names
from gaitsim.trajectory import Cyclic, Event, GaitTrajectory, Phase, Provenance

__all__ = [
    "Biped",
    "Cyclic",
    "Event",
    "GaitTrajectory",
    "GaitsimError",
    "ModelError",
    "PaperCoordinates",
    "Phase",
    "PhysicsDivergenceError",
    "Provenance",
    "TrajectoryError",
    "__version__",
    "load_model",
    "model_names",
    "versions",
]

try:
    __version__ = _metadata.version("gaitsim")
except _metadata.PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"


def versions() -> dict[str, str]:
    """The versions a result depends on: gaitsim (package metadata) and MuJoCo."""
    import mujoco

    return {"gaitsim": __version__, "mujoco": mujoco.__version__}
