"""Maps between MuJoCo coordinates and each paper's coordinates.

The MJCF models have physical legs (``left_*``, ``right_*``) and relative hinge angles; the papers
reason in stance/swing labels and absolute link angles. Both maps are linear:
``paper = P @ qpos + c`` and ``paper_dot = P @ qvel``, with ``P`` built from the kinematic tree of
the compiled `mujoco.MjModel`, so the map can never disagree with the model.

Conventions (signs are ours, the papers' figures are not in their texts; each model card,
mjcf/<model>/README.md, "Frames, units and coordinates"):
  * ``x``, ``y``: world position of the hip (the trunk origin), m; ``y`` is the height.
  * absolute angle of a link: its rotation from its orientation in the standing pose
    (``qpos = 0``) about the world +y axis, rad, positive turning +z toward +x: a positive trunk
    angle leans forward, a positive leg angle swings the foot backward. It is the sum of the hinge
    angles from the root down to that link.
  * relative joint angles theta are MuJoCo's hinge ``qpos`` (child link relative to parent).
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from gaitsim.errors import ModelError

__all__ = ["PaperCoordinates", "STANCE_SIDES", "other_side"]

STANCE_SIDES = ("left", "right")


def other_side(side: str) -> str:
    """Returns ``"right"`` for ``"left"`` and vice versa."""
    _check_side(side)
    return "right" if side == "left" else "left"


def _check_side(side: str) -> None:
    if side not in STANCE_SIDES:
        raise ModelError(f"stance must be one of {list(STANCE_SIDES)}, got {side!r}")


@dataclasses.dataclass(frozen=True, eq=False)
class PaperCoordinates:
    """Linear map between MuJoCo ``qpos``/``qvel`` and a paper's generalised coordinates.

    Attributes:
        names: paper coordinate symbols in order, e.g. ``("x", "y", "q1", ..., "q7")``.
        targets: what each symbol measures, with ``{stance}``/``{swing}`` placeholders:
            ``"hip_x"``, ``"hip_z"``, a body name whose absolute angle it is, or
            ``"joint:<name>"``: that joint's ``qpos`` (a user model's coordinates are its joints).
        joint_names: MuJoCo joint names in ``qpos`` order.
        root_pos: the trunk body's position in its parent frame at ``qpos = 0``, (3,) m.
        abs_angle: per body name, the ``qpos`` indices of the hinges summed to get its angle.
        root_joints: the slide joints along x and z of the planar root.
    """

    names: tuple[str, ...]
    targets: tuple[str, ...]
    joint_names: tuple[str, ...]
    root_pos: np.ndarray
    abs_angle: dict[str, tuple[int, ...]]
    root_joints: tuple[str, str] = ("rootx", "rootz")

    @classmethod
    def from_model(
        cls,
        model: mujoco.MjModel,
        names: tuple[str, ...],
        targets: tuple[str, ...],
        *,
        root: str = "trunk",
        root_joints: tuple[str, str] = ("rootx", "rootz"),
    ) -> PaperCoordinates:
        """Builds the map from a compiled model whose ``root`` body carries the planar root."""
        if model.nq != model.nv:
            raise ModelError(f"paper coordinates need nq == nv, got nq={model.nq}, nv={model.nv}")
        joint_names = tuple(model.joint(j).name for j in range(model.njnt))
        abs_angle: dict[str, tuple[int, ...]] = {}
        for b in range(1, model.nbody):
            idx: list[int] = []
            body = b
            while body > 0:
                for j in range(
                    model.body_jntadr[body], model.body_jntadr[body] + model.body_jntnum[body]
                ):
                    if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
                        idx.append(int(model.jnt_qposadr[j]))
                body = model.body_parentid[body]
            abs_angle[model.body(b).name] = tuple(sorted(idx))
        coords = cls(
            names=tuple(names),
            targets=tuple(targets),
            joint_names=joint_names,
            root_pos=np.array(model.body_pos[model.body(root).id]),
            abs_angle=abs_angle,
            root_joints=tuple(root_joints),
        )
        if len(names) != model.nq or len(targets) != model.nq:
            raise ModelError(f"paper coordinates must number nq={model.nq}, got {len(names)}")
        for side in STANCE_SIDES:  # fail at construction if the map is not invertible
            if abs(np.linalg.det(coords.matrix(stance=side))) < 0.5:
                raise ModelError("paper coordinates do not determine qpos uniquely")
        return coords

    def _resolve(self, target: str, stance: str) -> str:
        return target.format(stance=stance, swing=other_side(stance))

    def matrix(self, *, stance: str) -> np.ndarray:
        """Returns ``P`` (nq, nq) with ``paper = P @ qpos + offset``, for the given stance leg."""
        _check_side(stance)
        nq = len(self.joint_names)
        p = np.zeros((nq, nq))
        for row, target in enumerate(self.targets):
            target = self._resolve(target, stance)
            if target == "hip_x":
                p[row, self.joint_names.index(self.root_joints[0])] = 1.0
            elif target == "hip_z":
                p[row, self.joint_names.index(self.root_joints[1])] = 1.0
            elif target.startswith("joint:"):
                p[row, self.joint_names.index(target[6:])] = 1.0
            else:
                p[row, list(self.abs_angle[target])] = 1.0
        return p

    def offset(self) -> np.ndarray:
        """Returns ``c`` (nq,): the hip position at ``qpos = 0`` in the x and y rows."""
        c = np.zeros(len(self.targets))
        for row, target in enumerate(self.targets):
            if target == "hip_x":
                c[row] = self.root_pos[0]
            elif target == "hip_z":
                c[row] = self.root_pos[2]
        return c

    def to_paper(self, qpos: np.ndarray, *, stance: str) -> np.ndarray:
        """Returns paper coordinates, (..., nq), from MuJoCo ``qpos`` (..., nq)."""
        return np.asarray(qpos) @ self.matrix(stance=stance).T + self.offset()

    def from_paper(self, x: np.ndarray, *, stance: str) -> np.ndarray:
        """Returns MuJoCo ``qpos`` (..., nq) from paper coordinates (..., nq)."""
        p = self.matrix(stance=stance)
        return np.linalg.solve(p, (np.asarray(x) - self.offset()).T).T

    def velocity_to_paper(self, qvel: np.ndarray, *, stance: str) -> np.ndarray:
        """Returns paper velocities (..., nv) from MuJoCo ``qvel`` (..., nv)."""
        return np.asarray(qvel) @ self.matrix(stance=stance).T

    def velocity_from_paper(self, xdot: np.ndarray, *, stance: str) -> np.ndarray:
        """Returns MuJoCo ``qvel`` (..., nv) from paper velocities (..., nv)."""
        return np.linalg.solve(self.matrix(stance=stance), np.asarray(xdot).T).T
