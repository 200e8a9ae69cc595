"""Forward-mode automatic differentiation on numpy arrays: exact Jacobians without a compiler.

A `Dual` carries a value array ``v`` (shape S) and its derivatives ``t`` (shape S + (n,)) with
respect to n inputs; every operation below applies the chain rule to the whole tangent block
at once, so one pass gives the value and all n columns of the Jacobian (exact to rounding).
The functions mirror the numpy names they replace (``xp.cos``, ``xp.linalg_solve``, ...) and
accept plain arrays and floats as constants. Only what `gaitsim.gaits.cyclic_grad` needs is
here: elementwise arithmetic, trigonometry, stacking, indexing, reductions, ``einsum``,
``matmul``, ``linalg.solve`` and value-driven selections (``where``, ``clip``, ``min``/``max``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["Dual", "variables"]


def variables(x: np.ndarray) -> Dual:
    """The inputs as a `Dual` with identity tangents: derivatives by x."""
    x = np.asarray(x, float)
    return Dual(x, np.eye(x.size).reshape(x.shape + (x.size,)))


def _v(a):
    return a.v if isinstance(a, Dual) else np.asarray(a, float)


def _n(*args) -> int | None:
    for a in args:
        if isinstance(a, Dual):
            return a.n
    return None


def _t(a, shape, n):
    """Tangent block of ``a`` broadcast to ``shape`` + (n,) (zeros for a constant)."""
    if isinstance(a, Dual):
        if a.t.shape[:-1] == tuple(shape):
            return a.t
        return np.broadcast_to(a.t, tuple(shape) + (n,))
    return np.zeros(tuple(shape) + (n,))


def _fit(t, shape):
    """``t`` broadcast to ``shape`` + its tangent axis (a no-op when it has that shape)."""
    if t.shape[:-1] == tuple(shape):
        return t
    return np.broadcast_to(t, tuple(shape) + t.shape[-1:])


def _axis(axis: int, ndim: int) -> int:
    return axis + ndim if axis < 0 else axis


def _expand_key(key, ndim: int):
    """An index with its Ellipsis spelled out, so that the tangent axis stays last."""
    key = key if isinstance(key, tuple) else (key,)
    if any(k is Ellipsis for k in key):
        used = sum(1 for k in key if k is not None and k is not Ellipsis)
        i = next(i for i, k in enumerate(key) if k is Ellipsis)
        key = key[:i] + (slice(None),) * (ndim - used) + key[i + 1 :]
    return key + (slice(None),) * (ndim - sum(1 for k in key if k is not None)) + (slice(None),)


class Dual:
    """A value and its derivatives by n inputs (tangent axis last)."""

    __array_ufunc__ = None  # numpy defers its operators to ours

    def __init__(self, v, t):
        self.v = v if type(v) is np.ndarray else np.asarray(v, float)
        self.t = t if type(t) is np.ndarray else np.asarray(t, float)

    n = property(lambda self: self.t.shape[-1])
    shape = property(lambda self: self.v.shape)
    ndim = property(lambda self: self.v.ndim)

    def __len__(self):
        return len(self.v)

    def __getitem__(self, key):
        return Dual(self.v[key], self.t[_expand_key(key, self.v.ndim)])

    def __neg__(self):
        return Dual(-self.v, -self.t)

    def __add__(self, o):
        if isinstance(o, Dual):
            v = self.v + o.v
            return Dual(v, _fit(self.t + o.t, v.shape))
        v = self.v + o
        return Dual(v, _fit(self.t, v.shape))

    __radd__ = __add__

    def __sub__(self, o):
        return self + (-o)

    def __rsub__(self, o):
        return (-self) + o

    def __mul__(self, o):
        if isinstance(o, Dual):
            v = self.v * o.v
            return Dual(v, _fit(self.t * o.v[..., None] + self.v[..., None] * o.t, v.shape))
        o = np.asarray(o, float)
        v = self.v * o
        return Dual(v, _fit(self.t * o[..., None], v.shape))

    __rmul__ = __mul__

    def __truediv__(self, o):
        if isinstance(o, Dual):
            return self * reciprocal(o)
        return self * (1.0 / np.asarray(o, float))

    def __rtruediv__(self, o):
        return reciprocal(self) * o

    def __pow__(self, p):
        return Dual(self.v**p, p * (self.v ** (p - 1))[..., None] * self.t)

    def __matmul__(self, o):
        return matmul(self, o)

    def __rmatmul__(self, o):
        return matmul(o, self)

    def __gt__(self, o):
        return self.v > _v(o)

    def __lt__(self, o):
        return self.v < _v(o)

    def __eq__(self, o):  # elementwise, as numpy's
        return self.v == _v(o)

    def __ne__(self, o):
        return self.v != _v(o)

    __hash__ = None

    @property
    def T(self):  # noqa: N802 - numpy's name
        """The transpose of a 2-D array (a 1-D one is its own)."""
        if self.v.ndim < 2:
            return self
        return Dual(self.v.T, np.swapaxes(self.t, 0, 1))

    def ravel(self):
        """The flattened array."""
        return Dual(self.v.ravel(), self.t.reshape(self.v.size, self.n))

    def reshape(self, *shape):
        """The array in a new shape."""
        shape = shape[0] if len(shape) == 1 and isinstance(shape[0], tuple) else shape
        v = self.v.reshape(shape)
        return Dual(v, self.t.reshape(v.shape + (self.n,)))

    def sum(self, axis=None):
        """Sum over ``axis`` (all by default)."""
        if axis is None:
            return Dual(self.v.sum(), self.t.reshape(self.v.size, self.n).sum(0))
        return Dual(self.v.sum(axis), self.t.sum(_axis(axis, self.v.ndim)))

    def max(self, axis):
        """Maximum along ``axis`` (the tangent of the largest value)."""
        return _pick(self, axis, np.argmax)

    def min(self, axis):
        """Minimum along ``axis`` (the tangent of the smallest value)."""
        return _pick(self, axis, np.argmin)

    def set(self, key, value):
        """A copy with ``self[key] = value`` (numpy's in-place assignment, functional)."""
        v, t = self.v.copy(), self.t.copy()
        v[key] = _v(value)
        tk = _expand_key(key, self.v.ndim)
        t[tk] = _t(value, v[key].shape, self.n)
        return Dual(v, t)

    def add_at(self, key, value):
        """A copy with ``self[key] += value``."""
        return self.set(key, self[key] + value)


def _pick(a: Dual, axis: int, arg) -> Dual:
    axis = _axis(axis, a.v.ndim)
    i = np.expand_dims(arg(a.v, axis=axis), axis)
    v = np.take_along_axis(a.v, i, axis).squeeze(axis)
    t = np.take_along_axis(a.t, i[..., None], axis).squeeze(axis)
    return Dual(v, t)


def _unary(a, f, df):
    if not isinstance(a, Dual):
        return f(np.asarray(a, float))
    return Dual(f(a.v), df(a.v)[..., None] * a.t)


def reciprocal(a):
    return _unary(a, lambda x: 1.0 / x, lambda x: -1.0 / x**2)


def cos(a):
    return _unary(a, np.cos, lambda x: -np.sin(x))


def sin(a):
    return _unary(a, np.sin, np.cos)


def sqrt(a):
    return _unary(a, np.sqrt, lambda x: 0.5 / np.sqrt(x))


def arccos(a):
    return _unary(a, np.arccos, lambda x: -1.0 / np.sqrt(1.0 - x**2))


def abs(a):  # noqa: A001 - numpy's name
    return _unary(a, np.abs, np.sign)


def arctan2(y, x):
    n = _n(y, x)
    yv, xv = _v(y), _v(x)
    v = np.arctan2(yv, xv)
    if n is None:
        return v
    r2 = xv**2 + yv**2
    return Dual(
        v, (xv / r2)[..., None] * _t(y, v.shape, n) - (yv / r2)[..., None] * _t(x, v.shape, n)
    )


def where(cond, a, b):
    n = _n(a, b)
    v = np.where(cond, _v(a), _v(b))
    if n is None:
        return v
    return Dual(v, np.where(np.asarray(cond)[..., None], _t(a, v.shape, n), _t(b, v.shape, n)))


def maximum(a, b):
    return where(_v(a) >= _v(b), a, b)


def minimum(a, b):
    return where(_v(a) <= _v(b), a, b)


def clip(a, lo, hi):
    return minimum(maximum(a, lo), hi)


def stack(items, axis=0):
    items = list(items)
    n = _n(*items)
    v = np.stack([_v(a) for a in items], axis)
    if n is None:
        return v
    ax = _axis(axis, v.ndim)
    shape = v.shape[:ax] + v.shape[ax + 1 :]
    return Dual(v, np.stack([_t(a, shape, n) for a in items], ax))


def concatenate(items, axis=0):
    items = list(items)
    n = _n(*items)
    v = np.concatenate([_v(a) for a in items], axis)
    if n is None:
        return v
    ax = _axis(axis, v.ndim)
    return Dual(v, np.concatenate([_t(a, _v(a).shape, n) for a in items], ax))


def broadcast_to(a, shape):
    if not isinstance(a, Dual):
        return np.broadcast_to(a, shape)
    return Dual(np.broadcast_to(a.v, shape), _t(a, shape, a.n))


def take_along_axis(a, idx, axis):
    axis = _axis(axis, a.v.ndim)
    return Dual(np.take_along_axis(a.v, idx, axis), np.take_along_axis(a.t, idx[..., None], axis))


def einsum(sub: str, a, b):
    """Two-operand einsum: the product rule on the tangent axis (letter ``Z``)."""
    ins, out = sub.split("->")
    sa, sb = ins.split(",")
    v = np.einsum(sub, _v(a), _v(b))
    n = _n(a, b)
    if n is None:
        return v
    t = np.zeros(v.shape + (n,))
    if isinstance(a, Dual):
        t = t + np.einsum(f"{sa}Z,{sb}->{out}Z", a.t, _v(b))
    if isinstance(b, Dual):
        t = t + np.einsum(f"{sa},{sb}Z->{out}Z", _v(a), b.t)
    return Dual(v, t)


def matmul(a, b):
    na, nb = _v(a).ndim, _v(b).ndim
    sub = {(2, 2): "ij,jk->ik", (2, 1): "ij,j->i", (1, 2): "j,jk->k", (1, 1): "j,j->"}[(na, nb)]
    return einsum(sub, a, b)


def dot(a, b):
    return matmul(a, b)


def outer(a, b):
    return einsum("i,j->ij", a, b)


def linalg_solve(a, b):
    """X = a^-1 b for stacks of square a (..., m, m) and b (..., m, k); x' = a^-1 (b' - a' x)."""
    av, bv = _v(a), _v(b)
    if bv.ndim == av.ndim - 1:  # a vector right-hand side
        out = linalg_solve(a, b[..., None])
        return out[..., 0]
    x = np.linalg.solve(av, bv)
    n = _n(a, b)
    if n is None:
        return x
    rhs = _t(b, x.shape, n)
    if isinstance(a, Dual):
        rhs = rhs - np.einsum("...ijZ,...jk->...ikZ", a.t, x)
    shp = rhs.shape
    sol = np.linalg.solve(av, rhs.reshape(shp[:-2] + (shp[-2] * n,)))
    return Dual(x, sol.reshape(shp))


def zeros(shape):
    return np.zeros(shape)


def value(a) -> np.ndarray:
    """The value of a `Dual` or an array."""
    return _v(a)


def jacobian(a, n: int) -> np.ndarray:
    """The tangent block (shape + (n,)) of a `Dual`, zeros for a constant."""
    return _t(a, _v(a).shape, n).copy()


def transpose(a, axes):
    """Numpy's transpose with explicit axes; the tangent axis stays last."""
    if not isinstance(a, Dual):
        return np.transpose(a, axes)
    return Dual(np.transpose(a.v, axes), np.transpose(a.t, tuple(axes) + (a.v.ndim,)))
