"""Registry of the biped models: ``load_model(name, **variant)``.

Each model is one MJCF folder under ``mjcf/<name>/`` (menagerie style). Variants are built from
that one file with `mujoco.MjSpec`, never by copying XML. The returned `Biped` bundles the
compiled `mujoco.MjModel` with the names gaitsim needs (joints in ``qpos`` order, actuators,
contact sites per foot), the actuated-joint selection, the left/right relabelling and the map to
the paper's coordinates.
"""

from __future__ import annotations

import copy
import dataclasses
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

import mujoco
import numpy as np

from gaitsim import params, user_mjcf
from gaitsim.coordinates import PaperCoordinates, other_side
from gaitsim.errors import ModelError
from gaitsim.params import Param

__all__ = [
    "Biped",
    "MODELS",
    "load_model",
    "mjcf_dir",
    "model_names",
    "paper_of",
    "parameter_table",
    "summary",
    "variant_options",
]

_ROOT_JOINTS = MappingProxyType({"x": "rootx", "z": "rootz", "pitch": "rooty"})
_SENSORS = MappingProxyType({"left": "left_foot_contact", "right": "right_foot_contact"})
_FALL_HEIGHT = 0.5  # m, hip height below which a bundled biped has fallen
_USER_FALL = 0.5  # a user model has fallen below this fraction of its reference hip height


def mjcf_dir() -> Path:
    """Returns the folder holding ``<model>/<model>.xml`` (``GAITSIM_MJCF_DIR`` overrides)."""
    env = os.environ.get("GAITSIM_MJCF_DIR")
    if env:
        return Path(env)
    packaged = Path(__file__).resolve().parent / "_mjcf"
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parent.parent / "mjcf"


@dataclasses.dataclass(frozen=True, eq=False)
class Biped:
    """A compiled biped model and everything gaitsim needs to address it by name.

    Attributes:
        name: model id, e.g. ``"aoustin7"``.
        variant: the variant options it was built with (read-only mapping).
        model: the compiled scene (robot + floor), ready for `mujoco.MjData`.
        spec: the edited `mujoco.MjSpec` it was compiled from; take ``spec.copy()`` before
            editing it further. (Build variants from the spec, not from ``spec.to_xml()``:
            MuJoCo writes XML with 6 significant digits.)
        joint_names: joint names in ``qpos`` order (nq = nv for every model).
        actuator_names: actuator names in ``ctrl`` order (each named after its joint).
        actuated_dofs: ``qvel`` index driven by each actuator, (nu,).
        contact_sites: per physical foot, the site names of its contact points.
        coordinates: map to the paper's generalised coordinates.
        parameters: the parameter rows this variant uses, with sources.
        height: length of the kinematic chain from sole to the top of the trunk, m (a user
            model: the hip height at its reference pose).
        root_body: the body carrying the planar root joints.
        root_joints: the planar root's joints by role, ``{"x": ..., "z": ..., "pitch": ...}``.
        floor_geom: the floor plane geom.
        hip_site: the site at the root body's origin (the hip of the bundled models).
        camera: the tracking camera of the video.
        contact_geoms: per physical foot, its collision geoms.
        contact_sensors: per physical foot, its contact sensor (``reduce="netforce"``).
        zmp_feet: per flat foot, ``(ankle site, heel, toe)``: the ZMP must lie between ``heel`` m
            behind and ``toe`` m ahead of the ankle (Kaddar 14); empty for point feet.
        fall_height: hip height below which the biped has fallen, m.
    """

    name: str
    variant: Mapping[str, Any]
    model: mujoco.MjModel
    spec: mujoco.MjSpec
    joint_names: tuple[str, ...]
    actuator_names: tuple[str, ...]
    actuated_dofs: np.ndarray
    contact_sites: Mapping[str, tuple[str, ...]]
    coordinates: PaperCoordinates
    parameters: tuple[Param, ...]
    height: float
    root_body: str = "trunk"
    root_joints: Mapping[str, str] = dataclasses.field(default_factory=lambda: _ROOT_JOINTS)
    floor_geom: str = "floor"
    hip_site: str = "hip"
    camera: str = "track"
    contact_geoms: Mapping[str, tuple[str, ...]] | None = None
    contact_sensors: Mapping[str, str] = dataclasses.field(default_factory=lambda: _SENSORS)
    zmp_feet: Mapping[str, tuple[str, float, float]] = dataclasses.field(
        default_factory=lambda: MappingProxyType({})
    )
    fall_height: float = _FALL_HEIGHT

    @property
    def nq(self) -> int:
        """Number of position coordinates."""
        return self.model.nq

    @property
    def nv(self) -> int:
        """Number of velocity coordinates (equal to nq)."""
        return self.model.nv

    @property
    def nu(self) -> int:
        """Number of actuators."""
        return self.model.nu

    @property
    def total_mass(self) -> float:
        """Total mass of the robot in kg."""
        return float(self.model.body_subtreemass[self.model.body(self.root_body).id])

    @property
    def actuation_matrix(self) -> np.ndarray:
        """Returns B (nv, nu): generalised force of a unit torque of each actuator."""
        b = np.zeros((self.nv, self.nu))
        b[self.actuated_dofs, np.arange(self.nu)] = self.model.actuator_gear[:, 0]
        return b

    @property
    def unactuated_dofs(self) -> np.ndarray:
        """Returns the ``qvel`` indices no actuator drives (the root, passive joints)."""
        return np.setdiff1d(np.arange(self.nv), self.actuated_dofs)

    @property
    def all_contact_sites(self) -> tuple[str, ...]:
        """Every contact site, left foot first."""
        return self.contact_sites["left"] + self.contact_sites["right"]

    @property
    def all_contact_geoms(self) -> tuple[str, ...]:
        """Every foot collision geom, left foot first (bundled models: named like the sites)."""
        geoms = self.contact_geoms or self.contact_sites
        return geoms["left"] + geoms["right"]

    def side_of(self, site: str) -> str:
        """Returns the physical foot, ``"left"`` or ``"right"``, of a contact site."""
        for side, sites in self.contact_sites.items():
            if site in sites:
                return side
        raise ModelError(
            f"unknown contact site {site!r} for {self.name!r}; available: {self.all_contact_sites}"
        )

    def root_index(self, role: str) -> int:
        """Returns the ``qpos`` index of a planar root joint: ``"x"``, ``"z"`` or ``"pitch"``."""
        return self.joint_index(self.root_joints[role])

    def joint_index(self, joint: str) -> int:
        """Returns the ``qpos`` index of a named joint (every joint has one coordinate)."""
        try:
            return self.joint_names.index(joint)
        except ValueError:
            raise ModelError(
                f"unknown joint {joint!r} in {self.name!r}; available: {list(self.joint_names)}"
            ) from None

    def mirror_permutation(self) -> np.ndarray:
        """Returns the ``qpos`` permutation that swaps every ``left_*`` with its ``right_*``."""
        perm = np.arange(self.nq)
        for i, joint in enumerate(self.joint_names):
            for a, b in (("left_", "right_"), ("right_", "left_")):
                if joint.startswith(a):
                    perm[i] = self.joint_names.index(b + joint[len(a) :])
        return perm

    def mirror(self, q: np.ndarray) -> np.ndarray:
        """Relabels left and right legs and arms in ``qpos``/``qvel``/``qacc`` arrays (..., nq)."""
        return np.asarray(q)[..., self.mirror_permutation()]

    def mirror_ctrl(self, ctrl: np.ndarray) -> np.ndarray:
        """Relabels left and right in a ``ctrl`` array (..., nu)."""
        names = self.actuator_names
        perm = [
            names.index(n.replace("left_", "@").replace("right_", "left_").replace("@", "right_"))
            for n in names
        ]
        return np.asarray(ctrl)[..., perm]

    def to_paper(self, qpos: np.ndarray, *, stance: str = "left") -> np.ndarray:
        """Returns the paper's coordinates (..., nq) of ``qpos`` with the given stance leg."""
        return self.coordinates.to_paper(qpos, stance=stance)

    def from_paper(self, x: np.ndarray, *, stance: str = "left") -> np.ndarray:
        """Returns ``qpos`` (..., nq) from the paper's coordinates with the given stance leg."""
        return self.coordinates.from_paper(x, stance=stance)

    def stance_swing_names(self, *, stance: str) -> dict[str, str]:
        """Returns the physical name of each stance/swing-labelled joint, e.g. ``swing_knee``."""
        swing = other_side(stance)
        out = {}
        for joint in self.joint_names:
            for side, label in ((stance, "stance"), (swing, "swing")):
                if joint.startswith(side + "_"):
                    out[label + joint[len(side) :]] = joint
        return out

    def make_data(self, *, key: str | None = "home") -> mujoco.MjData:
        """Returns a fresh `mujoco.MjData`, reset to the named keyframe and forwarded."""
        data = mujoco.MjData(self.model)
        if key is not None:
            mujoco.mj_resetDataKeyframe(self.model, data, self.model.key(key).id)
        mujoco.mj_forward(self.model, data)
        return data


# --- variant builders ---------------------------------------------------------------------------
def _set_inertia(spec: mujoco.MjSpec, body: str, *, mass: float | None = None, b: float) -> None:
    """Sets a planar link's mass and its inertia B about +y (x: B, z: B/10, never in the plane)."""
    bd = spec.body(body)
    if mass is not None:
        bd.mass = mass
    bd.inertia = [b, b, b / 10.0]


def _aoustin7_spec(
    spec: mujoco.MjSpec, *, params_set: str = params.AOUSTIN7_DEFAULT_SET
) -> list[Param]:
    if params_set not in params.AOUSTIN7_SETS:
        raise ModelError(
            f"unknown params_set {params_set!r} for 'aoustin7';"
            f" available: {list(params.AOUSTIN7_SETS)}"
        )
    s = {k: p.value for k, p in params.AOUSTIN7_SETS[params_set].items()}
    _set_inertia(spec, "trunk", mass=s["m3"], b=s["B3"])
    for side in ("left", "right"):
        _set_inertia(spec, f"{side}_thigh", b=s["B2"])
        _set_inertia(spec, f"{side}_arm", mass=s["m6"], b=s["B6"])
    return [*params.AOUSTIN7_COMMON.values(), *params.AOUSTIN7_SETS[params_set].values()]


def _kaddar9_spec(spec: mujoco.MjSpec, *, arms: str = "active", k: float = 0.0) -> list[Param]:
    if arms not in params.KADDAR9_ARM_MODES:
        raise ModelError(
            f"unknown arms mode {arms!r} for 'kaddar9'; available: {list(params.KADDAR9_ARM_MODES)}"
        )
    if not np.isfinite(k) or k < 0:
        raise ModelError(f"shoulder spring k must be a finite value >= 0 N*m/rad, got {k!r}")
    if arms == "bound" and k != 0:
        raise ModelError(
            "shoulder spring k needs shoulder joints; arms='bound' welds them (use k=0)"
        )
    rows = list(params.KADDAR9.values())
    for side in ("left", "right"):
        name = f"{side}_shoulder"
        if arms in ("bound", "passive"):
            spec.delete(spec.actuator(name))
        if arms == "bound":
            spec.delete(spec.joint(name))
        else:
            spec.joint(name).stiffness[0] = k
    if arms == "bound":
        spec.compiler.fusestatic = True  # arms merge into the trunk: 29.27 kg, COM 0.1788 m
    if arms != "bound":
        rows.append(
            Param(
                "k",
                float(k),
                "N*m/rad",
                "shoulder torsional spring, springref = arm along trunk",
                "C variant",
            )
        )
    return rows


def _roussel4_spec(spec: mujoco.MjSpec) -> list[Param]:
    return list(params.ROUSSEL4.values())


@dataclasses.dataclass(frozen=True)
class _Entry:
    build: Callable[..., list[Param]]
    variants: Mapping[str, tuple[Any, ...]]  # option -> allowed values (() = any number)
    paper_names: tuple[str, ...]
    paper_targets: tuple[str, ...]
    contact_sites: Mapping[str, tuple[str, ...]]
    height: Callable[[Mapping[str, Param]], float]
    paper: str


_POINT_FEET = MappingProxyType({"left": ("left_tip",), "right": ("right_tip",)})
_KADDAR_FEET = MappingProxyType(
    {"left": ("left_heel", "left_toe"), "right": ("right_heel", "right_toe")}
)

MODELS: Mapping[str, _Entry] = MappingProxyType(
    {
        "aoustin7": _Entry(
            build=_aoustin7_spec,
            variants={"params_set": tuple(params.AOUSTIN7_SETS)},
            paper_names=("x", "y", "q1", "q2", "q3", "q4", "q5", "q6", "q7"),
            paper_targets=(
                "hip_x",
                "hip_z",
                "{stance}_shin",
                "{stance}_thigh",
                "trunk",
                "{swing}_thigh",
                "{swing}_shin",
                "{stance}_arm",
                "{swing}_arm",
            ),
            contact_sites=_POINT_FEET,
            height=lambda p: p["l1"].value + p["l2"].value + p["l3"].value,
            paper="Aoustin & Formal'skii (2008), On optimal swinging of the biped arms",
        ),
        "kaddar9": _Entry(
            build=_kaddar9_spec,
            variants={"arms": params.KADDAR9_ARM_MODES, "k": ()},
            paper_names=("x_h", "y_h", "q_p1", "q_p2", "q1", "q2", "q3", "q4", "q5", "q6", "q7"),
            paper_targets=(
                "hip_x",
                "hip_z",
                "{stance}_foot",
                "{swing}_foot",
                "{stance}_shin",
                "{stance}_thigh",
                "trunk",
                "{swing}_thigh",
                "{swing}_shin",
                "{stance}_arm",
                "{swing}_arm",
            ),
            contact_sites=_KADDAR_FEET,
            height=lambda p: (
                p["h_p"].value + p["l_tibia"].value + p["l_femur"].value + p["l_trunk"].value
            ),
            paper="Kaddar, Aoustin & Chevallereau (2015), Arm swing effects on walking gaits",
        ),
        "roussel4": _Entry(
            build=_roussel4_spec,
            variants={},
            paper_names=("x", "y", "q1", "q2", "q3", "q4"),
            paper_targets=(
                "hip_x",
                "hip_z",
                "{stance}_shin",
                "{stance}_thigh",
                "{swing}_thigh",
                "{swing}_shin",
            ),
            contact_sites=_POINT_FEET,
            height=lambda p: p["l_thigh"].value + p["l_shank"].value,
            paper=(
                "Roussel, Canudas-de-Wit & Goswami (1998),"
                " Methods for energy-optimal gait generation"
            ),
        ),
    }
)


def model_names() -> list[str]:
    """Returns the registered model ids, sorted."""
    return sorted(MODELS)


def _entry(name: str) -> _Entry:
    if name not in MODELS:
        raise ModelError(f"unknown model {name!r}; available: {model_names()}")
    return MODELS[name]


def _check_variant(name: str, entry: _Entry, variant: Mapping[str, Any]) -> dict[str, Any]:
    out = {}
    for key, value in variant.items():
        if key not in entry.variants:
            raise ModelError(
                f"unknown variant option {key!r} for {name!r};"
                f" available: {sorted(entry.variants) or 'none'}"
            )
        allowed = entry.variants[key]
        if allowed and value not in allowed:
            raise ModelError(f"unknown {key} {value!r} for {name!r}; available: {list(allowed)}")
        if not allowed:
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ModelError(
                    f"variant option {key} of {name!r} must be a number, got {value!r}"
                ) from None
        out[key] = value
    return out


def _build_spec(name: str, variant: Mapping[str, Any]) -> tuple[mujoco.MjSpec, tuple[Param, ...]]:
    entry = _entry(name)
    spec = mujoco.MjSpec.from_file(str(mjcf_dir() / name / "scene.xml"))
    spec.compile()  # compile once before structural edits so keyframes are remapped
    rows = entry.build(spec, **variant)
    return spec, tuple(rows)


def load_model(name: str | None = None, **variant: Any) -> Biped:
    """Builds a biped model by name, or a user's planar biped from its MJCF file.

    Args:
        name: one of `model_names()`: ``"aoustin7"``, ``"kaddar9"``, ``"roussel4"``; or
            ``"mjcf"`` (or None with ``path``): a user model (`gaitsim.user_mjcf`).
        **variant: model options; ``aoustin7``: ``params_set`` in ``winter`` (default),
            ``printed``, ``decimal``; ``kaddar9``: ``arms`` in ``active`` (default), ``bound``,
            ``passive`` and shoulder spring ``k`` in N*m/rad (default 0). A user model:
            ``path`` (the MJCF file), the feet as ``feet={"left": names, "right": names}`` or
            as ``left="NAME[,NAME...]"``, ``right=...`` (sites, or one collision geom each),
            and optionally ``sha256``, the content hash the file must still have.

    Returns:
        A `Biped` holding its own `mujoco.MjModel` of the scene and its own spec: a bundled
        model is compiled once per process and variant, and each call returns copies
        (``mj_copyModel``, ``MjSpec.copy``), ~20 times faster than a compile. A user model's
        ``variant`` records ``path`` (absolute), ``sha256``, ``left`` and ``right``.

    Raises:
        ModelError: unknown model, option or value; inconsistent options; a user model that is
            missing, changed, not a planar biped, or whose feet are unknown or ambiguous.
    """
    if name is None and "path" in variant or name == user_mjcf.USER_MODEL:
        return _load_user(**variant)
    if name is None:
        raise ModelError(f"load_model needs a model id or path=...; available: {model_names()}")
    entry = _entry(name)
    variant = _check_variant(name, entry, variant)
    key = (name, tuple(sorted(variant.items())))
    if key not in _BUILT:
        _BUILT[key] = _build(name, entry, variant)
    built = _BUILT[key]
    return dataclasses.replace(built, model=copy.copy(built.model), spec=built.spec.copy())


#: the bundled models compiled in this process, by (name, variant): `load_model` copies them
_BUILT: dict[tuple, Biped] = {}


def _build(name: str, entry: _Entry, variant: dict[str, Any]) -> Biped:
    spec, rows = _build_spec(name, variant)
    model = spec.compile()
    # welded arms have no coordinate: Kaddar's q keeps n + 1 angles, n = 6 with bound arms
    kept = [
        (n, t)
        for n, t in zip(entry.paper_names, entry.paper_targets, strict=True)
        if not (t.endswith("_arm") and variant.get("arms") == "bound")
    ]
    coords = PaperCoordinates.from_model(
        model, tuple(n for n, _ in kept), tuple(t for _, t in kept)
    )
    table = {p.symbol: p for p in rows}
    zmp = {}
    if "l_p" in table:  # flat feet (kaddar9): the ZMP between heel and toe, from the ankle
        zmp = {s: (f"{s}_ankle", table["l_p"].value, table["l_d"].value) for s in ("left", "right")}
    return Biped(
        name=name,
        variant=MappingProxyType(dict(variant)),
        model=model,
        spec=spec,
        joint_names=_joint_names(model),
        actuator_names=tuple(model.actuator(a).name for a in range(model.nu)),
        actuated_dofs=_actuated_dofs(model),
        contact_sites=entry.contact_sites,
        coordinates=coords,
        parameters=rows,
        height=entry.height(table),
        zmp_feet=MappingProxyType(zmp),
    )


def _joint_names(model: mujoco.MjModel) -> tuple[str, ...]:
    return tuple(model.joint(j).name for j in range(model.njnt))


def _actuated_dofs(model: mujoco.MjModel) -> np.ndarray:
    return np.array(
        [model.jnt_dofadr[model.actuator_trnid[a, 0]] for a in range(model.nu)], dtype=int
    )


_USER_OPTIONS = ("path", "feet", "left", "right", "sha256")


def _load_user(**options: Any) -> Biped:
    """`load_model` of a user MJCF model (`gaitsim.user_mjcf`)."""
    unknown = sorted(set(options) - set(_USER_OPTIONS))
    if unknown:
        raise ModelError(
            f"unknown option {unknown[0]!r} for a user MJCF model; available: {list(_USER_OPTIONS)}"
        )
    if "path" not in options:
        raise ModelError("a user MJCF model needs path=... (CLI: --mjcf PATH)")
    feet = dict(options.get("feet") or {})
    for side in user_mjcf.SIDES:
        if options.get(side):
            feet[side] = options[side]
    sha = options.get("sha256")
    user = user_mjcf.build(options["path"], feet, sha256=None if sha is None else str(sha))
    spec = user.spec
    model = spec.compile()
    joints = _joint_names(model)
    missing = [j for j in joints if not j]
    if missing:
        raise ModelError(f"every joint of a user model must be named; joints: {list(joints)}")
    names = tuple(model.actuator(a).name for a in range(model.nu))
    if not all(names):
        raise ModelError(f"every actuator of a user model must be named; actuators: {list(names)}")
    roots = (user.root_joints["x"], user.root_joints["z"])
    coords = PaperCoordinates.from_model(
        model, joints, tuple(f"joint:{j}" for j in joints), root=user.root_body, root_joints=roots
    )
    variant = {
        "path": user.path,
        "sha256": user.sha256,
        "left": ",".join(user.feet["left"]),
        "right": ",".join(user.feet["right"]),
    }
    return Biped(
        name=user_mjcf.USER_MODEL,
        variant=MappingProxyType(variant),
        model=model,
        spec=spec,
        joint_names=joints,
        actuator_names=names,
        actuated_dofs=_actuated_dofs(model),
        contact_sites=user.contact_sites,
        coordinates=coords,
        parameters=(),
        height=user.height,
        root_body=user.root_body,
        root_joints=user.root_joints,
        floor_geom=user.floor_geom,
        hip_site=user.hip_site,
        camera=user.camera,
        contact_geoms=user.contact_geoms,
        contact_sensors=user.contact_sensors,
        zmp_feet=user.zmp_feet,
        fall_height=_USER_FALL * user.height,
    )


def parameter_table(name: str, **variant: Any) -> list[Param]:
    """Returns the parameter rows (with sources) of a model variant."""
    return list(load_model(name, **variant).parameters)


def paper_of(name: str) -> str:
    """Returns the paper a model reproduces."""
    return _entry(name).paper


def variant_options(name: str) -> Mapping[str, tuple[Any, ...]]:
    """Returns each variant option of a model and its allowed values (empty: a number)."""
    return _entry(name).variants


def summary(biped: Biped) -> dict[str, float]:
    """Returns derived quantities of a compiled model, read from the `mujoco.MjModel` itself.

    Keys: ``total_mass`` (kg), ``height`` (m, sole to the top of the trunk chain),
    ``com_height_standing`` (m, COM height at ``qpos = 0``), ``nq``, ``nu``, and where the model
    has shoulder joints ``arm_period`` (s): the small-oscillation period of one arm swinging about
    its shoulder with the trunk fixed, Kaddar eq. (22), spring included.
    """
    m = biped.model
    data = mujoco.MjData(m)
    mujoco.mj_forward(m, data)
    out = {
        "total_mass": biped.total_mass,
        "height": biped.height,
        "com_height_standing": float(data.subtree_com[m.body(biped.root_body).id][2]),
        "nq": m.nq,
        "nu": m.nu,
    }
    if "left_shoulder" in biped.joint_names:
        arm = m.body("left_arm").id
        jnt = m.joint("left_shoulder").id
        out["arm_period"] = params.pendulum_period(
            inertia_com=float(m.body_inertia[arm][1]),
            mass=float(m.body_mass[arm]),
            com_distance=float(np.linalg.norm(m.body_ipos[arm])),
            k=float(m.jnt_stiffness[jnt]),
        )
    return out
