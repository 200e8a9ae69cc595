"""Where the copies of `replay.engine` live: one `mujoco.MjData`, or a `mujoco.batch.Batch`.

Both expose the same (n, ...) arrays (``fields``: the `replay.controller.KINEMATIC_FIELDS` and
``ctrl``), the same per-copy access for the rare events (`load` returns an MjData at the copy's
state with its stages computed, `store` writes it back) and the same step: one ``mj_step2`` of
the recorded state, then the position and velocity stages of the new one (``mj_step1``), which
is what ``Batch.step(stage=mjSTAGE_VEL)`` does per copy, bit for bit.
"""

from __future__ import annotations

import mujoco
import mujoco.batch
import numpy as np

from replay.controller import KINEMATIC_FIELDS

__all__ = ["RECORD_STATE", "BatchBackend", "BatchView", "SingleBackend"]

#: the state a sample records: with its ``ctrl``, `mujoco.mj_forward` reproduces its contact forces
RECORD_STATE = (
    mujoco.mjtState.mjSTATE_TIME
    | mujoco.mjtState.mjSTATE_PHYSICS
    | mujoco.mjtState.mjSTATE_WARMSTART
)
_STATE = mujoco.mjtState.mjSTATE_INTEGRATION
_VEL = int(mujoco.mjtStage.mjSTAGE_VEL)
_FIELDS = (*KINEMATIC_FIELDS, "ctrl")


class SingleBackend:
    """One copy in one MjData (``n = 1``); ``fields`` are views of its arrays."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData):
        self.n, self.model, self.data = 1, model, data
        self.fields = {name: getattr(data, name)[None] for name in _FIELDS}
        self._warn = data.warning.number
        self._time = np.zeros(1)
        mujoco.mj_forward(model, data)

    def models(self) -> list[mujoco.MjModel]:
        """The simulated model of each copy."""
        return [self.model]

    def time(self) -> np.ndarray:
        """The copies' simulation times, (n,)."""
        self._time[0] = self.data.time
        return self._time

    def load(self, i: int) -> mujoco.MjData:
        """Copy ``i`` in an MjData with its stages computed (its own for this backend)."""
        mujoco.mj_forward(self.model, self.data)
        return self.data

    def store(self, i: int, data: mujoco.MjData) -> None:
        """Writes an edited copy back (nothing to do: `load` returned the copy itself)."""

    def state_of(self, i: int) -> np.ndarray:
        """Copy ``i``'s integration state, (1, nstate)."""
        out = np.empty((1, mujoco.mj_stateSize(self.model, _STATE)))
        mujoco.mj_getState(self.model, self.data, out[0], _STATE)
        return out

    def forward(self, ids: np.ndarray) -> None:
        """Position and velocity stages of the copies ``ids`` after edits."""
        mujoco.mj_forward(self.model, self.data)

    def record(self, i: int, out: np.ndarray) -> None:
        """Writes copy ``i``'s `RECORD_STATE` into ``out``."""
        mujoco.mj_getState(self.model, self.data, out, RECORD_STATE)

    def step(self, ids: np.ndarray) -> list[tuple[int, str]]:
        """Steps the copies ``ids``; returns (copy, message) of those MuJoCo refused."""
        d = self.data
        mujoco.mj_step2(self.model, d)
        self._diverged = []
        if self._warn.any():  # one test per step; the names only when it fails
            self._diverged = [(0, [mujoco.mjtWarning(w).name for w in np.flatnonzero(self._warn)])]
        elif not np.isfinite(d.qvel).all():
            self._diverged = [(0, ["non-finite qvel"])]
        mujoco.mj_step1(self.model, d)
        return []

    def diverged(self, ids: np.ndarray) -> list[tuple[int, list[str]]]:
        """(copy, warning names) of the copies ``ids`` whose last step diverged."""
        return self._diverged


class BatchBackend:
    """n copies in a persistent `mujoco.batch.Batch` (one MjModel per copy, shared when equal)."""

    def __init__(self, models: list[mujoco.MjModel], states: np.ndarray, nthread: int):
        self.n = len(models)
        self._models = models
        self.batch = mujoco.batch.Batch(models[0], nsim=self.n, nthread=nthread, persistent=True)
        if any(m is not models[0] for m in models):
            self.batch.set_models(models)
        # every field is bound before the first call (a field bound later reads zero until then)
        self.fields = {name: self.batch.bind(name) for name in (*_FIELDS, "time")}
        self._state = self.batch.state
        self._state[:] = states
        self._scratch: dict[int, mujoco.MjData] = {}
        self.batch.forward(stage=_VEL)

    def models(self) -> list[mujoco.MjModel]:
        """The simulated model of each copy."""
        return self._models

    def time(self) -> np.ndarray:
        """The copies' simulation times, (n,)."""
        return self.fields["time"]

    def _data(self, i: int) -> mujoco.MjData:
        m = self._models[i]
        if id(m) not in self._scratch:
            self._scratch[id(m)] = mujoco.MjData(m)
        return self._scratch[id(m)]

    def load(self, i: int) -> mujoco.MjData:
        """Copy ``i`` in a scratch MjData of its model with its stages computed."""
        d = self._data(i)
        mujoco.mj_setState(self._models[i], d, self._state[i], _STATE)
        mujoco.mj_forward(self._models[i], d)
        return d

    def store(self, i: int, data: mujoco.MjData) -> None:
        """Writes an edited copy back into the batch."""
        mujoco.mj_getState(self._models[i], data, self._state[i], _STATE)

    def state_of(self, i: int) -> np.ndarray:
        """Copy ``i``'s integration state, (1, nstate)."""
        return np.array(self._state[i : i + 1])

    def forward(self, ids: np.ndarray) -> None:
        """Position and velocity stages of the copies ``ids`` after edits."""
        self.batch.forward(ids, stage=_VEL)

    def record(self, i: int, out: np.ndarray) -> None:
        """Writes copy ``i``'s `RECORD_STATE` into ``out`` (through its integration state)."""
        d = self._data(i)
        mujoco.mj_setState(self._models[i], d, self._state[i], _STATE)
        mujoco.mj_getState(self._models[i], d, out, RECORD_STATE)

    def step(self, ids: np.ndarray) -> list[tuple[int, str]]:
        """Steps the copies ``ids``; returns (copy, message) of those MuJoCo refused."""
        try:
            self.batch.step(ids, stage=_VEL)
        except mujoco.batch.SimulationError as exc:
            return [(int(i), str(self.batch.error(int(i)))) for i in exc.ids]
        return []

    def diverged(self, ids: np.ndarray) -> list[tuple[int, list[str]]]:
        """(copy, warning names) of the copies ``ids`` whose last step diverged."""
        out = []
        warning, qvel = self.batch.warning, self.fields["qvel"]
        if not (warning[:, :, 0].any() or not np.isfinite(qvel).all()):
            return out  # the usual case, tested over every copy at once
        for i in ids[np.any(warning[ids, :, 0] > 0, axis=1)]:
            out.append(
                (int(i), [mujoco.mjtWarning(w).name for w in np.flatnonzero(warning[i, :, 0] > 0)])
            )
        for i in ids[~np.all(np.isfinite(qvel[ids]), axis=1)]:
            if all(j != i for j, _ in out):
                out.append((int(i), ["non-finite qvel"]))
        return out


class BatchView:
    """The controller's model at the states of n copies (position and velocity stages)."""

    def __init__(self, model: mujoco.MjModel, n: int, nthread: int):
        self.batch = mujoco.batch.Batch(model, nsim=n, nthread=nthread)
        self.fields = {name: self.batch.bind(name) for name in (*KINEMATIC_FIELDS, "time")}

    def forward(self, ids: np.ndarray) -> None:
        """Position and velocity stages of the copies ``ids``."""
        self.batch.forward(ids, stage=_VEL)
