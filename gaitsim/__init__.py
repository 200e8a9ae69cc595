"""gaitsim: MuJoCo simulation and validation of optimised biped walking gaits."""

from gaitsim._version import __version__, versions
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
