"""The trajectory contract: validation, exact save/load round trips, cyclic step relabelling."""

import copy
import dataclasses
import json
import os
import pickle
import zipfile

import numpy as np
import pytest
from gait_examples import aoustin7_gait, kaddar9_gait, minimal_gait

from gaitsim import models
from gaitsim.errors import GaitsimError, TrajectoryError
from gaitsim.trajectory import (
    SCHEMA,
    SCHEMA_VERSION,
    Cyclic,
    Event,
    GaitTrajectory,
    Phase,
    Provenance,
)

EXAMPLES = {"aoustin7": aoustin7_gait, "kaddar9": kaddar9_gait, "roussel4-minimal": minimal_gait}


@pytest.fixture(scope="module")
def aoustin():
    return aoustin7_gait()


@pytest.fixture(scope="module")
def kaddar():
    return kaddar9_gait()


@pytest.fixture(params=sorted(EXAMPLES), ids=sorted(EXAMPLES))
def example(request):
    return EXAMPLES[request.param]()


def _fields(traj):
    return {f.name: getattr(traj, f.name) for f in dataclasses.fields(traj)}


def _assert_bitwise(a: GaitTrajectory, b: GaitTrajectory) -> None:
    for key in ("t", "qpos", "qvel", "qacc", "ctrl"):
        x, y = getattr(a, key), getattr(b, key)
        assert x.dtype == y.dtype == np.float64 and x.shape == y.shape
        assert x.tobytes() == y.tobytes(), key
    for site in a.contact_forces or {}:
        assert a.contact_forces[site].tobytes() == b.contact_forces[site].tobytes()
    for ea, eb in zip(a.events, b.events, strict=True):
        assert list(ea.data) == list(eb.data)
        for key in ea.data:
            assert ea.data[key].tobytes() == eb.data[key].tobytes()


# --- construction -------------------------------------------------------------------------------
def test_examples_are_valid(aoustin, kaddar):
    assert aoustin.model == "aoustin7" and dict(aoustin.variant) == {"params_set": "winter"}
    assert aoustin.n_samples == 51 and aoustin.duration == 0.5
    assert aoustin.qpos.shape == (51, 9) and aoustin.ctrl.shape == (51, 6)
    assert aoustin.phases == (Phase(0.0, 0.5, "single_support", ("left_tip",)),)
    assert aoustin.events[0].kind == "impulsive_reset" and aoustin.events[0].t == 0.5
    # the variant is stored as the model normalises it: k becomes a float
    assert dict(kaddar.variant) == {"arms": "passive", "k": 4.8}
    assert kaddar.nq == 11 and kaddar.nu == 6
    assert [p.kind for p in kaddar.phases] == ["double_support", "single_support"]
    assert kaddar.actuator_names == models.load_model("kaddar9", arms="passive").actuator_names


def test_arrays_are_read_only_copies():
    biped = models.load_model("roussel4")
    t = np.linspace(0, 1, 4)
    q = np.zeros((4, biped.nq))
    traj = GaitTrajectory.from_biped(
        biped, t=t, qpos=q, qvel=q, qacc=q, phases=[(0.0, 1.0, "single_support", ["left_tip"])]
    )
    q[0, 0] = 5.0
    assert traj.qpos[0, 0] == 0.0
    with pytest.raises(ValueError, match="read-only"):
        traj.qpos[0, 0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        traj.model = "aoustin7"
    with pytest.raises(TypeError):
        traj.variant["x"] = 1
    # tuples given for phases are converted to Phase
    assert traj.phases[0] == Phase(0.0, 1.0, "single_support", ("left_tip",))
    assert traj.ctrl.shape == (4, biped.nu) and not traj.ctrl.any()


def test_replace_revalidates(aoustin):
    ballistic = dataclasses.replace(aoustin, ctrl=np.zeros_like(aoustin.ctrl))
    assert not ballistic.ctrl.any() and ballistic.phases == aoustin.phases
    with pytest.raises(TrajectoryError, match=r"phases\[0\]\.t1 must equal t\[-1\] = 1\.0"):
        dataclasses.replace(aoustin, t=aoustin.t * 2, events=())


def _bad(traj, **changes):
    fields = _fields(traj)
    fields.update(changes)
    return fields


CASES = [
    (
        "qpos-columns",
        lambda a: {"qpos": a.qpos[:, :8]},
        r"qpos must have 9 columns \(nq\) for model 'aoustin7', got 8",
    ),
    (
        "qvel-rows",
        lambda a: {"qvel": a.qvel[:50]},
        r"qvel must have 51 rows \(one per sample of t\), got 50",
    ),
    (
        "qacc-1d",
        lambda a: {"qacc": a.qacc[:, 0]},
        r"qacc must be a 2-D array \(N, nv\) = \(51, 9\), got shape \(51,\)",
    ),
    (
        "ctrl-nu",
        lambda a: {"ctrl": np.zeros((51, 8))},
        r"ctrl must have 6 columns \(nu\) for model 'aoustin7', got 8",
    ),
    (
        "qpos-nan",
        lambda a: {"qpos": np.where(np.arange(9) == 4, np.nan, a.qpos)},
        r"qpos must be finite, got nan at sample 0, column 'left_knee' \(51 non-finite\)",
    ),
    (
        "qvel-strings",
        lambda a: {"qvel": a.qvel.astype(str)},
        r"qvel must be a real numeric array, got dtype <U\d+",
    ),
    (
        "t-repeated",
        lambda a: {"t": np.r_[a.t[:3], a.t[2], a.t[4:]]},
        r"t must be strictly increasing, got t\[3\] = 0\.02 <= t\[2\] = 0\.02",
    ),
    ("t-inf", lambda a: {"t": np.r_[a.t[:-1], np.inf]}, r"t must be finite, got inf at index 50"),
    ("t-one", lambda a: {"t": a.t[:1]}, r"t must have at least 2 samples, got 1"),
    (
        "joint-order",
        lambda a: {"joint_names": a.joint_names[::-1]},
        r"joint_names must equal the qpos order of model 'aoustin7' \['rootx', ",
    ),
    (
        "model",
        lambda a: {"model": "hydroid"},
        r"model: unknown model 'hydroid'; available: \['aoustin7', 'kaddar9', 'roussel4'\]",
    ),
    (
        "variant",
        lambda a: {"variant": {"arms": "bound"}},
        r"variant: unknown variant option 'arms' for 'aoustin7'; available: \['params_set'\]",
    ),
    (
        "variant-type",
        lambda a: {"variant": {"params_set": ["winter"]}},
        r"variant option 'params_set' must be a string or a number, got \['winter'\]",
    ),
    (
        "phase-gap",
        lambda a: {
            "phases": (
                Phase(0.0, 0.2, "single_support", ("left_tip",)),
                Phase(0.25, 0.5, "single_support", ("left_tip",)),
            )
        },
        r"phases\[1\]\.t0 must equal phases\[0\]\.t1 = 0\.2 \(no gap or overlap\), got 0\.25",
    ),
    (
        "phase-end",
        lambda a: {"phases": (Phase(0.0, 0.4, "single_support", ("left_tip",)),)},
        r"phases\[0\]\.t1 must equal t\[-1\] = 0\.5, got 0\.4",
    ),
    (
        "phase-site",
        lambda a: {"phases": (Phase(0.0, 0.5, "single_support", ("left_toe",)),)},
        r"phases\[0\]\.contacts has unknown contact site 'left_toe' for model 'aoustin7'; "
        r"available: \['left_tip', 'right_tip'\]",
    ),
    (
        "phase-double-one-foot",
        lambda a: {"phases": (Phase(0.0, 0.5, "double_support", ("left_tip",)),)},
        r"phases\[0\] is double_support, so its contacts must be on both feet, got "
        r"\['left_tip'\] on the left foot only",
    ),
    (
        "phases-empty",
        lambda a: {"phases": ()},
        r"phases must not be empty; expected a schedule covering t = \[0\.0, 0\.5\]",
    ),
    (
        "event-outside",
        lambda a: {"events": (Event(kind="takeoff", t=0.51),)},
        r"events\[0\]\.t must lie in \[t\[0\], t\[-1\]\] = \[0\.0, 0\.5\], got 0\.51",
    ),
    (
        "event-order",
        lambda a: {"events": (Event(kind="takeoff", t=0.3), Event(kind="impact", t=0.1))},
        r"events must be in time order, got events\[1\]\.t = 0\.1 < events\[0\]\.t = 0\.3",
    ),
    (
        "event-site",
        lambda a: {"events": (Event(kind="impact", t=0.5, contacts=("right_heel",)),)},
        r"events\[0\]\.contacts has unknown contact site 'right_heel'",
    ),
    (
        "event-qvel",
        lambda a: {"events": (Event(kind="impact", t=0.5, data={"qvel_plus": np.zeros(11)}),)},
        r"events\[0\]\.data\['qvel_plus'\] must have shape \(9,\) \(nv\) for model 'aoustin7', "
        r"got \(11,\)",
    ),
    (
        "event-impulse",
        lambda a: {
            "events": (Event(kind="impulsive_reset", t=0.5, data={"I_minus": np.zeros(9)}),)
        },
        r"events\[0\]\.data\['I_minus'\] must have shape \(6,\) \(nu\)",
    ),
    (
        "event-ground-impulse",
        lambda a: {
            "events": (Event(kind="impulsive_reset", t=0.5, data={"impulse_left_tip": [1.0]}),)
        },
        r"events\[0\]\.data\['impulse_left_tip'\] must have shape \(2,\) "
        r"\(\[tangential x, normal z\]\)",
    ),
    (
        "force-shape",
        lambda a: {"contact_forces": {"left_tip": np.zeros((51, 3))}},
        r"contact_forces\['left_tip'\] must have shape \(N, 2\) = \(51, 2\) "
        r"\[tangential x, normal z\], got \(51, 3\)",
    ),
    (
        "force-site",
        lambda a: {"contact_forces": {"left_heel": np.zeros((51, 2))}},
        r"contact_forces has unknown contact site 'left_heel'",
    ),
    (
        "force-nan",
        lambda a: {"contact_forces": {"right_tip": np.full((51, 2), np.nan)}},
        r"contact_forces\['right_tip'\] must be finite, got nan at sample 0, "
        r"column 'tangential_x'",
    ),
    ("cyclic", lambda a: {"cyclic": 0.45}, r"cyclic must be a Cyclic or None, got 0\.45"),
    (
        "provenance",
        lambda a: {"provenance": {"generator": "x"}},
        r"provenance must be a Provenance, got \{'generator': 'x'\}",
    ),
]


@pytest.mark.parametrize(("change", "message"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_construction_rejects(aoustin, change, message):
    with pytest.raises(TrajectoryError, match=message) as info:
        GaitTrajectory(**_bad(aoustin, **change(aoustin)))
    assert "\n" not in str(info.value)
    assert isinstance(info.value, GaitsimError) and isinstance(info.value, ValueError)


def test_single_support_on_both_feet_is_rejected(kaddar):
    with pytest.raises(
        TrajectoryError,
        match=r"phases\[0\] is single_support, so its contacts must be on one foot, got "
        r"\['left_heel', 'right_toe'\] on both",
    ):
        dataclasses.replace(
            kaddar, phases=(Phase(0.0, 0.6, "single_support", ("left_heel", "right_toe")),)
        )


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: Phase(0.0, 1.0, "flight", ("left_tip",)), r"Phase\.kind must be one of"),
        (lambda: Phase(1.0, 1.0, "single_support", ("left_tip",)), r"Phase\.t1 must be greater"),
        (
            lambda: Phase(0.0, 1.0, "single_support", "left_tip"),
            r"Phase\.contacts must be a sequence of names, got the string 'left_tip'",
        ),
        (lambda: Phase(0.0, 1.0, "single_support", ()), r"Phase\.contacts must name at least"),
        (
            lambda: Phase(0.0, float("nan"), "single_support", ("a",)),
            r"Phase\.t1 must be a finite number, got nan",
        ),
        (lambda: Phase(True, 1.0, "single_support", ("a",)), r"Phase\.t0 must be a finite"),
        (lambda: Event(kind="landing", t=0.0), r"Event\.kind must be one of \['impulsive_reset'"),
        (
            lambda: Event(kind="impact", t=0.0, data={"bad key": [1.0]}),
            r"Event\.data keys must match",
        ),
        (
            lambda: Event(kind="impact", t=0.0, data={"x": [np.inf]}),
            r"Event\.data\['x'\] must be finite, got inf at index 0",
        ),
        (lambda: Cyclic(mirror=1, advance_x=0.4), r"Cyclic\.mirror must be True or False"),
        (lambda: Cyclic(advance_x=float("inf")), r"Cyclic\.advance_x must be a finite number"),
        (lambda: Provenance(generator=""), r"provenance\.generator must be a non-empty string"),
        (
            lambda: Provenance(generator="g", parameters={"f": object()}),
            r"provenance\.parameters\['f'\] must be JSON data",
        ),
        (
            lambda: Provenance(generator="g", solver={"gap": float("inf")}),
            r"provenance\.solver\['gap'\] must be finite to be stored as JSON, got inf",
        ),
        (
            lambda: Provenance(generator="g", costs={"W": "low"}),
            r"provenance\.costs\['W'\] must be a finite number, got 'low'",
        ),
        (
            lambda: Provenance(generator="g", parameters={1: 2}),
            r"provenance\.parameters keys must be strings, got 1",
        ),
    ],
    ids=lambda x: x if isinstance(x, str) else "",
)
def test_parts_reject(make, message):
    with pytest.raises(TrajectoryError, match=message):
        make()


def test_provenance_normalises_numpy_values():
    prov = Provenance(generator="g", parameters={"L": np.float64(0.45), "n": np.int64(3)})
    assert prov.parameters == {"L": 0.45, "n": 3}
    assert type(prov.parameters["n"]) is int
    assert prov.gaitsim_version == __import__("gaitsim").__version__


def test_phase_at(kaddar):
    assert kaddar.phase_at(0.0).kind == "double_support"
    assert kaddar.phase_at(0.15).kind == "single_support"  # a boundary starts the next phase
    assert kaddar.phase_at(0.6).kind == "single_support"
    with pytest.raises(TrajectoryError, match=r"time must lie in \[t\[0\], t\[-1\]\]"):
        kaddar.phase_at(0.7)


# --- storage ------------------------------------------------------------------------------------
def test_save_load_round_trip_is_exact(example, tmp_path):
    path = example.save(tmp_path / "gait.npz")
    loaded = GaitTrajectory.load(path)
    assert loaded == example
    _assert_bitwise(loaded, example)
    assert loaded.header() == example.header()
    assert loaded.provenance == example.provenance
    assert loaded.phases == example.phases and loaded.cyclic == example.cyclic
    # saving the loaded copy again stores the same header and arrays
    again = GaitTrajectory.load(loaded.save(tmp_path / "again.npz"))
    assert again == example


def test_round_trip_of_awkward_floats(tmp_path):
    """Subnormals, -0.0, values needing 17 digits and 1-ulp neighbours survive exactly."""
    biped = models.load_model("roussel4")
    t = np.array([0.1, 0.1 + 2**-52, 1 / 3, np.nextafter(1 / 3, 1), 7e-310 + 1.0, 2.0])
    q = np.zeros((6, biped.nq))
    q[0] = -0.0
    q[1] = 5e-324
    q[2] = np.pi
    q[3] = -1e300
    q[4] = np.nextafter(0.1, 1)
    edge = float(np.nextafter(0.5, 1))
    traj = GaitTrajectory.from_biped(
        biped,
        t=t,
        qpos=q,
        qvel=q[::-1],
        qacc=q,
        phases=[
            Phase(float(t[0]), edge, "single_support", ("left_tip",)),
            Phase(edge, 2.0, "double_support", ("left_tip", "right_tip")),
        ],
        events=[Event(kind="impact", t=edge, contacts=("right_tip",), data={"x": 5e-324})],
        cyclic=Cyclic(mirror=False, advance_x=1 / 3),
        provenance=Provenance(generator="g", costs={"W": 0.1 + 0.2}, parameters={"big": 10**30}),
    )
    loaded = GaitTrajectory.load(traj.save(tmp_path / "x.npz"))
    assert loaded == traj
    _assert_bitwise(loaded, traj)
    assert np.signbit(loaded.qpos[0, 0]) and loaded.events[0].data["x"] == 5e-324
    assert (
        loaded.provenance.costs["W"] == 0.1 + 0.2 and loaded.provenance.parameters["big"] == 10**30
    )


def test_pickle_and_copy_round_trip(example):
    """Sweep executors send trajectories between processes: pickling must be exact too."""
    again = pickle.loads(pickle.dumps(example))
    assert again == example
    _assert_bitwise(again, example)
    assert copy.deepcopy(example) == example
    assert pickle.loads(pickle.dumps(example.provenance)) == example.provenance
    for event in example.events:
        assert pickle.loads(pickle.dumps(event)) == event


def test_inequality(aoustin):
    other = dataclasses.replace(aoustin, ctrl=aoustin.ctrl + 1e-12)
    assert other != aoustin
    assert dataclasses.replace(aoustin, cyclic=None) != aoustin
    assert aoustin != "aoustin7"


def test_file_layout(aoustin, tmp_path):
    """The npz holds a uint8 JSON header and plain float64 arrays only."""
    path = aoustin.save(tmp_path / "gait.npz")
    with np.load(path, allow_pickle=False) as npz:
        files = set(npz.files)
        header = json.loads(npz["header"].tobytes().decode())
        assert npz["header"].dtype == np.uint8
        for key in files - {"header"}:
            assert npz[key].dtype == np.float64, key
    assert header["schema"] == SCHEMA and header["schema_version"] == SCHEMA_VERSION == 1
    assert header["model"] == "aoustin7" and header["variant"] == {"params_set": "winter"}
    assert header["joint_names"] == list(models.load_model("aoustin7").joint_names)
    assert header["events"][0]["data"] == [
        "qvel_minus",
        "qvel_plus",
        "I_minus",
        "I_plus",
        "impulse_right_tip",
        "impulse_left_tip",
    ]
    assert header["provenance"]["costs"] == {"W": 152.25, "C_Gamma": 0.0}
    assert header["cyclic"] == {"mirror": True, "advance_x": 0.45}
    assert files == {
        "header",
        "t",
        "qpos",
        "qvel",
        "qacc",
        "ctrl",
        "contact_force/left_tip",
        *(f"event/0/{k}" for k in header["events"][0]["data"]),
    }


def test_save_is_atomic(aoustin, kaddar, tmp_path, monkeypatch):
    path = tmp_path / "gait.npz"
    aoustin.save(path)
    kaddar.save(path)  # replaces
    assert GaitTrajectory.load(path) == kaddar
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gait.npz"]

    def crash(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(np, "savez_compressed", crash)
    with pytest.raises(TrajectoryError, match=r"cannot write trajectory to .*: No space left"):
        aoustin.save(path)
    assert GaitTrajectory.load(path) == kaddar  # the old file is intact
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gait.npz"]  # no temporary left


def test_save_into_missing_folder(aoustin, tmp_path):
    with pytest.raises(TrajectoryError, match=r"cannot write trajectory to '.*nope/g\.npz'"):
        aoustin.save(tmp_path / "nope" / "g.npz")


class _Sentinel:
    """Pickles to a call that creates a folder, so unpickling would be visible."""

    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (os.mkdir, (os.fspath(self.path),))


def test_load_never_unpickles(aoustin, tmp_path):
    marker = tmp_path / "unpickled"
    arrays = {k: np.asarray(v) for k, v in aoustin.arrays().items()}
    header = np.frombuffer(json.dumps(aoustin.header()).encode(), dtype=np.uint8)
    arrays["ctrl"] = np.array([_Sentinel(marker)], dtype=object)
    path = tmp_path / "evil.npz"
    np.savez(path, header=header, **arrays)  # pickles the object array
    with zipfile.ZipFile(path) as zf:
        assert b"unpickled" in zf.read("ctrl.npy")
    with pytest.raises(
        TrajectoryError,
        match=r"array 'ctrl' holds Python objects \(dtype object\); trajectory files hold only "
        r"numeric arrays and are never unpickled",
    ):
        GaitTrajectory.load(path)
    assert not marker.exists()
    with np.load(path, allow_pickle=True) as npz:  # control: unpickling would run the payload
        npz["ctrl"]
    assert marker.exists()


def test_load_errors_name_the_file(tmp_path):
    with pytest.raises(TrajectoryError, match=r"^.*missing\.npz: file not found$"):
        GaitTrajectory.load(tmp_path / "missing.npz")
    with pytest.raises(TrajectoryError, match=r"is a directory, expected an \.npz"):
        GaitTrajectory.load(tmp_path)


# --- cyclic steps -------------------------------------------------------------------------------
def _reference_step(traj, biped, k):
    """Step k built by hand with Biped.mirror / mirror_ctrl (a slow, obvious reference)."""
    qpos, qvel, qacc, ctrl = traj.qpos, traj.qvel, traj.qacc, traj.ctrl
    for _ in range(k):
        qpos, qvel, qacc, ctrl = (
            biped.mirror(qpos),
            biped.mirror(qvel),
            biped.mirror(qacc),
            biped.mirror_ctrl(ctrl),
        )
    qpos = qpos.copy()
    qpos[:, biped.joint_index("rootx")] += k * traj.cyclic.advance_x
    return traj.t + k * traj.duration, qpos, qvel, qacc, ctrl


@pytest.mark.parametrize("k", [1, 2, 3])
def test_step_matches_the_mirror_of_the_model(aoustin, k):
    biped = models.load_model("aoustin7")
    step = aoustin.step(k, biped)
    t, qpos, qvel, qacc, ctrl = _reference_step(aoustin, biped, k)
    assert np.array_equal(step.t, t)
    assert np.array_equal(step.qpos, qpos) and np.array_equal(step.qvel, qvel)
    assert np.array_equal(step.qacc, qacc) and np.array_equal(step.ctrl, ctrl)
    assert step == aoustin.step(k)  # the maps built without a Biped agree
    side = "right" if k % 2 else "left"
    other = "left" if k % 2 else "right"
    assert step.phases == (Phase(k * 0.5, (k + 1) * 0.5, "single_support", (f"{side}_tip",)),)
    event = step.events[0]
    assert event.t == (k + 1) * 0.5 and event.contacts == (f"{other}_tip", f"{side}_tip")
    src = aoustin.events[0].data
    assert np.array_equal(event.data["qvel_minus"], qvel[-1])
    mirrored = biped.mirror_ctrl(src["I_minus"]) if k % 2 else src["I_minus"]
    assert np.array_equal(event.data["I_minus"], mirrored)
    assert np.array_equal(event.data[f"impulse_{other}_tip"], src["impulse_right_tip"])
    assert list(step.contact_forces) == [f"{side}_tip"]


def test_step_relabels_heel_and_toe(kaddar):
    step = kaddar.step(1)
    assert step.phases[0].contacts == ("right_heel", "left_toe")
    assert step.phases[1].contacts == ("right_heel", "right_toe")
    assert [e.contacts for e in step.events] == [("left_toe",), ("left_heel",)]
    assert step.t[0] == 0.6 and step.phases[-1].t1 == step.t[-1]
    x = kaddar.joint_names.index("rootx")
    assert np.allclose(step.qpos[:, x], kaddar.qpos[:, x] + 0.5)
    assert step.step(0) is step and kaddar.step(0) is kaddar


def test_step_without_mirror(aoustin):
    plain = dataclasses.replace(aoustin, cyclic=Cyclic(mirror=False, advance_x=0.3))
    step = plain.step(1)
    assert step.phases[0].contacts == ("left_tip",)
    assert np.array_equal(step.qpos[:, 3:], plain.qpos[:, 3:])


def test_step_errors(aoustin):
    with pytest.raises(TrajectoryError, match=r"step\(k\) needs a cyclic relabelling"):
        dataclasses.replace(aoustin, cyclic=None).step(1)
    with pytest.raises(TrajectoryError, match=r"step index k must be an integer >= 0, got -1"):
        aoustin.step(-1)
    with pytest.raises(TrajectoryError, match=r"biped must be the trajectory's model 'aoustin7'"):
        aoustin.step(1, models.load_model("roussel4"))
