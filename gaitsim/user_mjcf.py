"""A user's planar biped in MJCF: what gaitsim reads from it and what it adds (`mujoco.MjSpec`).

The file is never written: gaitsim reads it into a `mujoco.MjSpec`, checks it is a planar biped
and adds, in memory, what it needs to address the model by role instead of by name:

* a **planar root**: one body (a child of the world) carrying a slide joint along world x, a
  slide joint along world z and a hinge about y, in any order and with any names; every other
  joint is a hinge (so nq = nv);
* **motor actuators** on those hinges (``<motor>``, any gear: ``ctrl`` is the actuator input and
  the torque is ``gear * ctrl``);
* a **floor**: the one plane geom of the worldbody;
* the **feet**, given per side as site names (point feet, or heel and toe points) or as one
  collision geom: a sphere (one point at its bottom, a site named after the geom), a capsule or
  a box (its heel and toe: the ends of its contact patch, sites ``<geom>_heel`` and
  ``<geom>_toe``), placed at the reference pose (the ``home`` keyframe, else ``qpos0``) with the
  sole facing the floor. ``site:NAME`` and ``geom:NAME`` say which one a name means where the
  model has both. The points of one foot lie on one body;
* gaitsim's own elements, all named ``gaitsim_*``: a ``hip`` site at the root body's origin,
  one contact sensor per foot (``reduce="netforce"``, ``data="found force torque pos"``), an
  ``ankle`` site per flat foot (at the foot body's hinge: the ZMP bounds of Kaddar (14) are
  measured from it), a ``track`` camera (``mode="trackcom"``), a ``home`` keyframe at ``qpos0``
  where the model has none, and an offscreen buffer of at least 640x480.

The trajectory of a gait records the model's absolute path and its content hash
(`model_sha256`: SHA-256 of the file and of every file it includes); a model that no longer has
that hash is refused. Every problem is a `ModelError` of one line that names the piece and lists
what the model has.
"""

from __future__ import annotations

import dataclasses
import hashlib
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import MappingProxyType

import mujoco
import numpy as np

from gaitsim.errors import ModelError

__all__ = [
    "SIDES",
    "USER_MODEL",
    "UserModel",
    "build",
    "model_sha256",
    "parse_feet",
]

USER_MODEL = "mjcf"  # the model id of every user MJCF model; its variant names the file
SIDES = ("left", "right")
_PREFIX = "gaitsim_"
_AXIS_TOL = 1e-6  # |1 - |cos|| below which a joint axis counts as along a world axis
_MIN_FRAME = (640, 480)  # px, the video's default frame
_MAX_LIST = 12  # names listed in a message


@dataclasses.dataclass(frozen=True, eq=False)
class UserModel:
    """A checked user MJCF model and the names gaitsim reads it by.

    Attributes:
        spec: the edited spec (gaitsim's sites, sensors, camera and key added), compiled once.
        path: absolute path of the MJCF file.
        sha256: content hash of the file and its includes (`model_sha256`).
        feet: per side, the names the feet were given by.
        root_body: the body carrying the planar root joints.
        root_joints: ``{"x": ..., "z": ..., "pitch": ...}``, the planar root's joint names.
        floor_geom: the floor plane.
        hip_site: gaitsim's site at the root body's origin.
        camera: gaitsim's tracking camera.
        contact_sites: per side, the foot's contact points (sites) in order heel to toe.
        contact_geoms: per side, the collision geoms of the foot.
        contact_sensors: per side, gaitsim's contact sensor of the foot.
        zmp_feet: per flat foot (two points), (ankle site, heel distance, toe distance) in m,
            measured along x from the ankle at the reference pose.
        height: hip height (root body origin above the floor) at the reference pose, m.
    """

    spec: mujoco.MjSpec
    path: str
    sha256: str
    feet: Mapping[str, tuple[str, ...]]
    root_body: str
    root_joints: Mapping[str, str]
    floor_geom: str
    hip_site: str
    camera: str
    contact_sites: Mapping[str, tuple[str, ...]]
    contact_geoms: Mapping[str, tuple[str, ...]]
    contact_sensors: Mapping[str, str]
    zmp_feet: Mapping[str, tuple[str, float, float]]
    height: float


def _listing(names: Sequence[str]) -> str:
    names = [n for n in names if n]
    if len(names) > _MAX_LIST:
        return str(names[:_MAX_LIST])[:-1] + f", ... ({len(names)} in all)]"
    return str(names)


def _includes(path: Path, seen: set[Path]) -> list[Path]:
    """The files ``path`` includes, depth first (unreadable XML: none; MuJoCo reports it)."""
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError):
        return []
    out = []
    for el in root.iter("include"):
        name = el.get("file")
        if not name:
            continue
        inc = (path.parent / name).resolve()
        if inc in seen or not inc.is_file():
            continue
        seen.add(inc)
        out += [inc, *_includes(inc, seen)]
    return out


def model_sha256(path: str | Path) -> str:
    """Returns the SHA-256 (hex) of an MJCF file and of every file it includes, in order."""
    path = Path(path).resolve()
    digest = hashlib.sha256()
    for p in [path, *_includes(path, {path})]:
        digest.update(p.read_bytes())
    return digest.hexdigest()


def parse_feet(items: Sequence[str]) -> dict[str, tuple[str, ...]]:
    """Parses ``--foot SIDE=NAME[,NAME...]`` options into ``{side: names}``.

    Raises:
        ModelError: a malformed item, an unknown or repeated side, an empty name.
    """
    feet: dict[str, tuple[str, ...]] = {}
    for item in items:
        side, eq, names = item.partition("=")
        side = side.strip()
        if not eq or side not in SIDES:
            raise ModelError(
                f"--foot must be left=NAME[,NAME...] or right=NAME[,NAME...], got {item!r}"
            )
        parts = tuple(n.strip() for n in names.split(","))
        if not all(parts):
            raise ModelError(f"--foot {side}: empty name in {item!r}")
        if side in feet:
            raise ModelError(f"--foot {side} is given twice; give its points in one list")
        feet[side] = parts
    return feet


def _check_feet(feet: Mapping[str, Sequence[str]]) -> dict[str, tuple[str, ...]]:
    out = {}
    for side in feet:
        if side not in SIDES:
            raise ModelError(f"feet: unknown side {side!r}; give {list(SIDES)}")
    for side in SIDES:
        names = feet.get(side)
        if isinstance(names, str):
            names = tuple(n.strip() for n in names.split(","))
        if not names:
            other = SIDES[1 - SIDES.index(side)]
            raise ModelError(
                f"the {side} foot is missing: give both feet, --foot left=NAME[,NAME...]"
                f" --foot right=NAME[,NAME...] (the {other} foot alone is not enough)"
                if other in feet
                else "feet are missing: give --foot left=NAME[,NAME...] --foot right=NAME[,...]"
                " (sites or collision geoms of the model)"
            )
        out[side] = tuple(names)
    return out


def _read_spec(path: Path) -> mujoco.MjSpec:
    if not path.exists():
        raise ModelError(f"--mjcf: no such file: '{path}'")
    if not path.is_file():
        raise ModelError(f"--mjcf: not a file: '{path}'")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
        spec.compile()  # once before edits, so keyframes are remapped
    except Exception as exc:  # MuJoCo's parser and compiler raise ValueError with XML context
        first = " ".join(str(exc).split())[:200]
        raise ModelError(
            f"--mjcf '{path}' is not a MuJoCo MJCF model that compiles: {first}"
        ) from None
    return spec


def _axis_is(axis: np.ndarray, world: int) -> bool:
    a = np.asarray(axis, float)
    n = np.linalg.norm(a)
    return n > 0 and abs(abs(a[world] / n) - 1.0) < _AXIS_TOL


def _joint_label(m: mujoco.MjModel, j: int) -> str:
    kind = {0: "free", 1: "ball", 2: "slide", 3: "hinge"}[int(m.jnt_type[j])]
    if kind in ("slide", "hinge"):
        kind += " " + "xyz"[int(np.argmax(np.abs(m.jnt_axis[j])))]
    return f"{m.joint(j).name or f'#{j}'} ({kind})"


def _planar_root(m: mujoco.MjModel) -> tuple[int, dict[str, str]]:
    """The root body id and its ``x``/``z``/``pitch`` joints; every other joint is a hinge."""
    slide, hinge = mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_HINGE
    jointed = [b for b in range(1, m.nbody) if m.body_parentid[b] == 0 and m.body_jntnum[b]]
    have = _listing([_joint_label(m, j) for j in range(m.njnt)])
    if len(jointed) != 1:
        bodies = _listing([m.body(b).name for b in jointed])
        raise ModelError(
            f"no planar root: gaitsim needs one body under the worldbody with slide x, slide z and"
            f" hinge y joints; the worldbody's jointed bodies are {bodies}; joints: {have}"
        )
    root = jointed[0]
    roles: dict[str, str] = {}
    for j in range(m.body_jntadr[root], m.body_jntadr[root] + m.body_jntnum[root]):
        t, axis = m.jnt_type[j], m.jnt_axis[j]
        role = (
            "x"
            if t == slide and _axis_is(axis, 0)
            else "z"
            if t == slide and _axis_is(axis, 2)
            else "pitch"
            if t == hinge and _axis_is(axis, 1)
            else None
        )
        if role is None or role in roles or not m.joint(j).name:
            role = None
        else:
            roles[role] = m.joint(j).name
        if role is None:
            break
    if len(roles) != 3 or m.body_jntnum[root] != 3:
        raise ModelError(
            f"no planar root: body {m.body(root).name!r} must carry exactly three named joints,"
            f" slide x, slide z and hinge y (any order); the model's joints: {have}"
        )
    for j in range(m.njnt):
        if m.jnt_bodyid[j] != root and m.jnt_type[j] != hinge:
            raise ModelError(
                f"joint {_joint_label(m, j)} is not a hinge: a planar biped has only hinges below"
                f" its planar root; the model's joints: {have}"
            )
    return root, roles


def _check_actuators(m: mujoco.MjModel, root: int) -> None:
    for a in range(m.nu):
        name = m.actuator(a).name or f"#{a}"
        motor = (
            m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
            and m.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_NONE
            and m.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
            and m.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
            and m.actuator_gainprm[a, 0] == 1.0
        )
        if not motor:
            raise ModelError(
                f"actuator {name!r} is not a motor on a joint: gaitsim drives <motor> actuators"
                " (any gear) on hinge joints"
            )
        if m.jnt_bodyid[m.actuator_trnid[a, 0]] == root:
            raise ModelError(f"actuator {name!r} drives a planar root joint; a biped cannot")
    if m.nu == 0:
        raise ModelError("the model has no actuators: gaitsim drives <motor> actuators on hinges")


def _floor(m: mujoco.MjModel) -> int:
    world = [g for g in range(m.ngeom) if m.geom_bodyid[g] == 0]
    planes = [g for g in world if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE]
    names = _listing([m.geom(g).name or f"#{g}" for g in world])
    if len(planes) != 1:
        what = "no floor" if not planes else "ambiguous floor"
        raise ModelError(
            f"{what}: gaitsim needs exactly one plane geom in the worldbody; its geoms: {names}"
        )
    g = planes[0]
    normal = np.zeros(9)
    mujoco.mju_quat2Mat(normal, m.geom_quat[g])
    if normal[8] < 1.0 - _AXIS_TOL:
        raise ModelError(f"the floor {names} must face +z (a level plane)")
    return g


def _reference_data(m: mujoco.MjModel) -> mujoco.MjData:
    d = mujoco.MjData(m)
    home = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")
    if home >= 0:
        mujoco.mj_resetDataKeyframe(m, d, home)
    mujoco.mj_forward(m, d)
    return d


def _collides(m: mujoco.MjModel, g: int) -> bool:
    return bool(m.geom_contype[g] or m.geom_conaffinity[g])


def _resolve(m: mujoco.MjModel, side: str, name: str) -> tuple[str, int]:
    """(``"site"`` or ``"geom"``, id) of one foot name."""
    kind = None
    if name.startswith(("site:", "geom:")):
        kind, name = name.split(":", 1)
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name)
    geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
    if kind is None and site >= 0 and geom >= 0:
        raise ModelError(
            f"--foot {side}: {name!r} is ambiguous, the model has a site and a geom of that name;"
            f" write site:{name} or geom:{name}"
        )
    if kind != "geom" and site >= 0:
        return "site", site
    if kind != "site" and geom >= 0:
        return "geom", geom
    sites = _listing([m.site(i).name for i in range(m.nsite)])
    geoms = _listing([m.geom(i).name for i in range(m.ngeom) if _collides(m, i)])
    what = {"site": "site", "geom": "geom", None: "site or geom"}[kind]
    raise ModelError(
        f"--foot {side}: the model has no {what} named {name!r}; its sites: {sites};"
        f" its collision geoms: {geoms}"
    )


def _geom_points(m: mujoco.MjModel, d: mujoco.MjData, g: int) -> list[np.ndarray]:
    """World points of a foot geom's contact patch at the reference pose: bottom, heel to toe."""
    pos, rot = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3)
    size, kind = m.geom_size[g], m.geom_type[g]
    down = np.array([0.0, 0.0, -1.0])
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return [pos + size[0] * down]
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        ends = [pos + s * size[1] * rot[:, 2] + size[0] * down for s in (-1.0, 1.0)]
    elif kind == mujoco.mjtGeom.mjGEOM_BOX:
        corners = np.array(
            [
                pos + rot @ (size * np.array([sx, sy, sz]))
                for sx in (-1, 1)
                for sy in (-1, 1)
                for sz in (-1, 1)
            ]
        )
        low = corners[corners[:, 2] < corners[:, 2].min() + 1e-9 + 1e-6 * size.max()]
        ends = [low[np.argmin(low[:, 0])], low[np.argmax(low[:, 0])]]
        ends = [np.array([e[0], pos[1], e[2]]) for e in ends]
    else:
        raise ModelError(
            f"foot geom {m.geom(g).name!r} is a {mujoco.mjtGeom(kind).name[7:].lower()}; gaitsim"
            " reads the contact patch of a sphere, capsule or box (or give the feet as sites)"
        )
    ends.sort(key=lambda p: p[0])
    if ends[1][0] - ends[0][0] < 1e-6:
        return [ends[0]]
    return ends


def _add_site(
    spec: mujoco.MjSpec, m: mujoco.MjModel, d: mujoco.MjData, body: int, name: str, world
) -> None:
    if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name) >= 0:
        raise ModelError(
            f"gaitsim adds a site {name!r} but the model already has one; give that foot as sites"
        )
    rot = d.xmat[body].reshape(3, 3)
    local = rot.T @ (np.asarray(world) - d.xpos[body])
    spec.body(m.body(body).name).add_site(name=name, pos=local.tolist(), size=[0.005, 0, 0])


def _feet(
    spec: mujoco.MjSpec, m: mujoco.MjModel, d: mujoco.MjData, feet: Mapping[str, tuple[str, ...]]
) -> tuple[dict, dict, dict]:
    """Adds sites for geom feet; returns per side (sites, geoms, body id, world x of the sites)."""
    sites: dict[str, tuple[str, ...]] = {}
    xs: dict[str, list[float]] = {}
    geoms: dict[str, tuple[str, ...]] = {}
    bodies: dict[str, int] = {}
    seen: dict[str, str] = {}
    for side in SIDES:
        names: list[str] = []
        xs[side] = []
        gs: list[int] = []
        owner: set[int] = set()
        for raw in feet[side]:
            kind, i = _resolve(m, side, raw)
            if kind == "site":
                body = int(m.site_bodyid[i])
                own = [g for g in range(m.ngeom) if m.geom_bodyid[g] == body and _collides(m, g)]
                if not own:
                    raise ModelError(
                        f"--foot {side}: site {m.site(i).name!r} is on body"
                        f" {m.body(body).name!r}, which has no collision geom to touch the floor"
                    )
                names.append(m.site(i).name)
                xs[side].append(float(d.site_xpos[i][0]))
                gs += own
            else:
                if not _collides(m, i):
                    raise ModelError(
                        f"--foot {side}: geom {m.geom(i).name!r} does not collide"
                        " (contype = conaffinity = 0)"
                    )
                body = int(m.geom_bodyid[i])
                points = _geom_points(m, d, i)
                base = m.geom(i).name
                labels = [base] if len(points) == 1 else [f"{base}_heel", f"{base}_toe"]
                for label, p in zip(labels, points, strict=True):
                    if label in seen:
                        raise ModelError(
                            f"--foot {side}: {base!r} is also a foot of the {seen[label]} side"
                        )
                    _add_site(spec, m, d, body, label, p)
                    names.append(label)
                    xs[side].append(float(p[0]))
                gs.append(i)
            owner.add(body)
        for n in names:
            if n in seen:
                raise ModelError(f"--foot {side}: {n!r} is also a point of the {seen[n]} foot")
            seen[n] = side
        if len(owner) != 1:
            raise ModelError(
                f"--foot {side}: the points of one foot must lie on one body, got bodies"
                f" {sorted(m.body(b).name for b in owner)}"
            )
        sites[side] = tuple(names)
        geoms[side] = tuple(dict.fromkeys(m.geom(g).name for g in gs))
        bodies[side] = owner.pop()
        if any(not m.geom(g).name for g in gs):
            raise ModelError(f"--foot {side}: the foot's collision geoms must be named")
    if bodies["left"] == bodies["right"]:
        raise ModelError("--foot: the left and right feet lie on the same body")
    return sites, geoms, bodies, xs


def build(path: str | Path, feet: Mapping[str, Sequence[str] | str], *, sha256: str | None = None):
    """Reads and checks a user MJCF biped and adds gaitsim's elements (module docstring).

    Args:
        path: the MJCF file (its includes are read relative to it).
        feet: ``{"left": names, "right": names}``: sites, or one collision geom, per foot.
        sha256: the hash the model must have (a gait's record), or None.

    Returns:
        A `UserModel`.

    Raises:
        ModelError: a missing, unreadable or changed file, or a missing or ambiguous piece.
    """
    path = Path(path).expanduser().resolve()
    feet = _check_feet(feet)
    spec = _read_spec(path)
    digest = model_sha256(path)
    if sha256 is not None and digest != sha256:
        raise ModelError(
            f"model '{path}' changed since the gait was imported (sha256 {sha256[:12]}... recorded,"
            f" {digest[:12]}... now): re-import the gait, or pass the original file with --mjcf"
        )
    m = spec.compile()
    root, roles = _planar_root(m)
    _check_actuators(m, root)
    floor = _floor(m)
    d = _reference_data(m)
    sites, geoms, bodies, xs = _feet(spec, m, d, feet)
    kinds = ((mujoco.mjtObj.mjOBJ_SITE, m.nsite), (mujoco.mjtObj.mjOBJ_CAMERA, m.ncam))
    taken = [
        n
        for kind, count in kinds
        for n in (mujoco.mj_id2name(m, kind, i) for i in range(count))
        if n and n.startswith(_PREFIX)
    ]
    if taken:
        raise ModelError(f"the model already uses gaitsim's prefix {_PREFIX!r}: {taken}")
    root_name = m.body(root).name
    if not root_name:
        raise ModelError("the planar root body must be named")
    floor_name = m.geom(floor).name
    if not floor_name:
        floor_name = _PREFIX + "floor"
        world = [g for g in range(m.ngeom) if m.geom_bodyid[g] == 0]
        spec.worldbody.geoms[world.index(floor)].name = floor_name
    hip = _PREFIX + "hip"
    spec.body(root_name).add_site(name=hip, pos=[0.0, 0.0, 0.0], size=[0.005, 0, 0])
    sensors, zmp = {}, {}
    for side in SIDES:
        sensors[side] = f"{_PREFIX}{side}_foot_contact"
        spec.add_sensor(
            name=sensors[side],
            type=mujoco.mjtSensor.mjSENS_CONTACT,
            objtype=mujoco.mjtObj.mjOBJ_BODY,
            objname=m.body(bodies[side]).name,
            intprm=[23, 3, 1],  # data="found force torque pos", reduce="netforce", num=1
        )
        if len(sites[side]) == 2:
            body = bodies[side]
            j = m.body_jntadr[body]
            anchor = d.xanchor[j] if m.body_jntnum[body] else d.site_xpos[m.site(sites[side][0]).id]
            ankle = f"{_PREFIX}{side}_ankle"
            _add_site(spec, m, d, body, ankle, anchor)
            x = xs[side]
            zmp[side] = (ankle, float(anchor[0] - min(x)), float(max(x) - anchor[0]))
    height = float(d.xpos[root][2] - d.geom_xpos[floor][2])
    camera = _PREFIX + "track"
    spec.worldbody.add_camera(
        name=camera,
        mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM,
        pos=[float(d.xpos[root][0]), float(d.xpos[root][1]) - 3.0 * height - 0.5, 0.75 * height],
        xyaxes=[1, 0, 0, 0, 0.1, 1],
    )
    spec.visual.global_.offwidth = max(spec.visual.global_.offwidth, _MIN_FRAME[0])
    spec.visual.global_.offheight = max(spec.visual.global_.offheight, _MIN_FRAME[1])
    if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home") < 0:
        spec.add_key(name="home", qpos=m.qpos0.tolist())
    frozen = MappingProxyType
    return UserModel(
        spec=spec,
        path=str(path),
        sha256=digest,
        feet=frozen(feet),
        root_body=root_name,
        root_joints=frozen(roles),
        floor_geom=floor_name,
        hip_site=hip,
        camera=camera,
        contact_sites=frozen(sites),
        contact_geoms=frozen(geoms),
        contact_sensors=frozen(sensors),
        zmp_feet=frozen(zmp),
        height=height,
    )
