"""Exception hierarchy of gaitsim.

Bad input raises a subclass of `GaitsimError` whose message is one line naming the field and
saying expected versus got; the CLI prints that line and exits with code 2.
"""

from __future__ import annotations

__all__ = ["GaitsimError", "ModelError", "TrajectoryError", "PhysicsDivergenceError"]


class GaitsimError(Exception):
    """Base class of every error gaitsim raises on purpose."""


class ModelError(GaitsimError, ValueError):
    """Unknown model, unknown variant, or an inconsistent variant combination."""


class TrajectoryError(GaitsimError, ValueError):
    """A trajectory or trajectory file fails validation."""


class PhysicsDivergenceError(GaitsimError, RuntimeError):
    """A MuJoCo simulation diverged; the message lists MuJoCo's warnings by name."""
