"""A tf buffer for offline bags: every /tf and /tf_static edge, looked up at any stamp.

The buffer holds each parent -> child edge of the tf tree either as one static transform
(``/tf_static``) or as a time series (``/tf``): stamps, translations and unit quaternions
``(x, y, z, w)``. A lookup of ``target <- source`` at time ``t`` walks both frames up to their
common ancestor and composes the edges, each taken at ``t``: translation interpolated linearly,
rotation by slerp between the two samples around ``t``. Stamps outside an edge's samples by more
than ``tolerance`` seconds are an extrapolation (:class:`TfExtrapolation`, the caller drops and
counts the state); frames with no path between them are a :class:`TfMissing`.

tf messages are small (a few edges at 10-100 Hz): the buffer is built in a first pass over only
the tf connections of a bag (:mod:`hsitool.ingest.ros`); an hour at 100 Hz over 3 edges is ~1 M
samples, 64 MB of float64.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "QUATERNION_TOLERANCE",
    "FrameTrack",
    "TfBuffer",
    "TfError",
    "TfExtrapolation",
    "TfInvalid",
    "TfMissing",
    "Transform",
    "check_transform",
    "normalised",
    "quat_mul",
    "quat_rotate",
    "slerp",
    "yaw_of",
]

F64 = np.ndarray


class TfError(Exception):
    """A transform that cannot be looked up."""


class TfInvalid(TfError):
    """A transform that is not a rigid motion: a non-finite value, or a rotation quaternion
    whose squared norm differs from 1 by more than tf2's 0.01 (tf2 ignores such a transform)."""


#: tf2's tolerance on a rotation quaternion: | |q|^2 - 1 | <= 0.01
QUATERNION_TOLERANCE = 0.01


def check_transform(
    translation: tuple[float, float, float], rotation: tuple[float, float, float, float]
) -> None:
    """Raise :class:`TfInvalid` unless the transform is finite with a unit quaternion."""
    values = (*translation, *rotation)
    if not all(math.isfinite(v) for v in values):
        raise TfInvalid(f"non-finite transform (translation {translation}, rotation {rotation})")
    norm2 = sum(v * v for v in rotation)
    if abs(norm2 - 1.0) > QUATERNION_TOLERANCE:
        raise TfInvalid(
            f"rotation quaternion {rotation} has norm {math.sqrt(norm2):.4g}, not 1 "
            f"(tf2 rejects | |q|^2 - 1 | > {QUATERNION_TOLERANCE})"
        )


class TfMissing(TfError):
    """No chain of tf edges joins the two frames."""


class TfExtrapolation(TfError):
    """The stamp lies outside the samples of an edge on the chain."""


def quat_mul(a: F64, b: F64) -> F64:
    """Hamilton product of quaternions ``(x, y, z, w)`` (broadcasting over leading axes)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def quat_rotate(q: F64, v: F64) -> F64:
    """Rotate vectors ``v`` (..., 3) by unit quaternions ``q`` (..., 4).

    ``v + w t + u x t`` with ``t = 2 u x v`` (``u`` the vector part), written out: np.cross on
    small arrays costs ~30x more.
    """
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    vx, vy, vz = v[..., 0], v[..., 1], v[..., 2]
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return np.stack(
        [
            vx + w * tx + (y * tz - z * ty),
            vy + w * ty + (z * tx - x * tz),
            vz + w * tz + (x * ty - y * tx),
        ],
        axis=-1,
    )


def slerp(q0: F64, q1: F64, s: F64 | float) -> F64:
    """Spherical interpolation from ``q0`` (s=0) to ``q1`` (s=1), the shorter way round.

    Broadcasts: quaternions (..., 4), fractions (...).
    """
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float)
    s = np.asarray(s, dtype=float)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0.0, -q1, q1)
    dot = np.minimum(np.abs(dot), 1.0)
    theta = np.arccos(dot)
    sin = np.sin(theta)
    near = dot > 0.9995  # nearly equal: normalised lerp is exact enough
    safe = np.where(near, 1.0, sin)
    w0 = np.where(near, 1.0 - s, np.sin((1.0 - s) * theta) / safe)
    w1 = np.where(near, s, np.sin(s * theta) / safe)
    return normalised(w0 * q0 + w1 * q1)


def yaw_of(q: F64) -> F64:
    """Rotation about z of quaternions ``(x, y, z, w)``; NaN for the all-zero (unset) one."""
    q = np.asarray(q, dtype=float)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    unset = (x == 0) & (y == 0) & (z == 0) & (w == 0)
    out: F64 = np.where(unset, np.nan, yaw)
    return out


def normalised(q: F64) -> F64:
    """Unit quaternions; the all-zero quaternion (an unset field) becomes the identity."""
    q = np.asarray(q, dtype=float)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    ident = np.zeros_like(q)
    ident[..., 3] = 1.0
    out: F64 = np.where(norm > 0, q / np.where(norm > 0, norm, 1.0), ident)
    return out


@dataclass(frozen=True)
class Transform:
    """A rigid transform: ``p_target = rotate(rotation, p_source) + translation``."""

    translation: F64
    rotation: F64

    @staticmethod
    def identity() -> Transform:
        return Transform(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]))

    def compose(self, inner: Transform) -> Transform:
        """``self ∘ inner``: first ``inner``, then ``self``."""
        return Transform(
            quat_rotate(self.rotation, inner.translation) + self.translation,
            normalised(quat_mul(self.rotation, inner.rotation)),
        )

    def inverse(self) -> Transform:
        conj = self.rotation * np.array([-1.0, -1.0, -1.0, 1.0])
        return Transform(-quat_rotate(conj, self.translation), conj)

    @functools.cached_property
    def matrix(self) -> F64:
        """The 3 x 3 rotation matrix."""
        x, y, z, w = (float(c) for c in self.rotation)
        return np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )

    def rotate(self, vectors: F64) -> F64:
        """Rotate vectors (n, 3) (velocities: no translation)."""
        out: F64 = vectors @ self.matrix.T
        return out

    def apply(self, points: F64) -> F64:
        """Transform points (n, 3)."""
        out: F64 = points @ self.matrix.T + self.translation
        return out

    def headings(self, quats: F64) -> F64:
        """Yaw in the target frame of orientations ``quats`` (n, 4); NaN for unset ones."""
        yaw = yaw_of(quats)
        if abs(self.rotation[0]) < 1e-12 and abs(self.rotation[1]) < 1e-12:  # about z only
            out: F64 = np.angle(np.exp(1j * (yaw + self.yaw())))
            return out
        turned = yaw_of(quat_mul(self.rotation, quats))
        out = np.where(np.isnan(yaw), np.nan, turned)
        return out

    def yaw(self) -> float:
        return float(yaw_of(self.rotation))


@dataclass
class _Edge:
    """One parent -> child edge: static (one sample) or a series of stamped samples."""

    static: bool
    stamps: list[float] = field(default_factory=list)
    trans: list[tuple[float, float, float]] = field(default_factory=list)
    rots: list[tuple[float, float, float, float]] = field(default_factory=list)
    _arrays: tuple[F64, F64, F64] | None = None

    def add(self, t: float, trans: tuple[float, float, float], rot: Iterable[float]) -> None:
        if self.static:  # a re-published static transform replaces the old one
            self.stamps, self.trans, self.rots = [], [], []
        self.stamps.append(t)
        self.trans.append(trans)
        self.rots.append(tuple(rot))  # type: ignore[arg-type]
        self._arrays = None

    def arrays(self) -> tuple[F64, F64, F64]:
        if self._arrays is None:
            t = np.asarray(self.stamps, dtype=float)
            order = np.argsort(t, kind="stable")
            self._arrays = (
                t[order],
                np.asarray(self.trans, dtype=float)[order],
                normalised(np.asarray(self.rots, dtype=float)[order]),
            )
        return self._arrays

    def at(self, times: F64, tolerance: float) -> tuple[F64, F64, F64]:
        """Translations (m, 3), rotations (m, 4) at ``times`` (m,), and where they exist."""
        stamps, trans, rots = self.arrays()
        m = len(times)
        if self.static:
            return np.repeat(trans[-1:], m, 0), np.repeat(rots[-1:], m, 0), np.ones(m, bool)
        ok = (times >= stamps[0] - tolerance) & (times <= stamps[-1] + tolerance)
        i1 = np.clip(np.searchsorted(stamps, times, side="right"), 0, len(stamps) - 1)
        i0 = np.clip(i1 - 1, 0, len(stamps) - 1)
        t0, t1 = stamps[i0], stamps[i1]
        span = t1 - t0
        frac = np.clip((times - t0) / np.where(span > 0, span, 1.0), 0.0, 1.0)
        frac = np.where(span > 0, frac, 0.0)
        tr = trans[i0] + frac[:, None] * (trans[i1] - trans[i0])
        return tr, slerp(rots[i0], rots[i1], frac), ok


class TfBuffer:
    """All tf edges of a recording; :meth:`lookup` composes them at a stamp."""

    def __init__(self, tolerance: float = 0.5) -> None:
        self.tolerance = float(tolerance)
        self._parent: dict[str, str] = {}
        self._edges: dict[str, _Edge] = {}  # keyed by child frame (tf is a tree)

    @staticmethod
    def _frame(name: str) -> str:
        return name.lstrip("/")

    def add(
        self,
        parent: str,
        child: str,
        t: float,
        translation: tuple[float, float, float],
        rotation: Iterable[float],
        *,
        static: bool,
    ) -> None:
        """Add one stamped edge ``parent -> child`` (a child keeps its latest parent); a
        transform that is not a rigid motion is a :class:`TfInvalid` (nothing is added)."""
        rotation = tuple(rotation)
        check_transform(translation, rotation)  # type: ignore[arg-type]
        parent, child = self._frame(parent), self._frame(child)
        edge = self._edges.get(child)
        if edge is None or self._parent.get(child) != parent or edge.static != static:
            edge = self._edges[child] = _Edge(static=static)
            self._parent[child] = parent
        edge.add(t, translation, rotation)

    @property
    def frames(self) -> set[str]:
        """Every frame named by an edge."""
        return set(self._parent) | set(self._parent.values())

    def has_frame(self, frame: str) -> bool:
        return self._frame(frame) in self.frames

    def edge_stamps(self, child: str) -> F64:
        """Sample stamps of the edge ending in ``child`` (empty for a static or unknown edge)."""
        edge = self._edges.get(self._frame(child))
        if edge is None or edge.static:
            return np.zeros(0)
        return edge.arrays()[0]

    def chain(self, frame: str) -> list[str]:
        """``frame`` and its ancestors, up to the root."""
        out = [self._frame(frame)]
        while out[-1] in self._parent and len(out) <= len(self._parent) + 1:
            out.append(self._parent[out[-1]])
        return out

    def _to_ancestor(self, frame: str, ancestor: str, times: F64) -> tuple[F64, F64, F64]:
        """From ``frame`` into its ancestor at ``times``: translations, rotations, found."""
        m = len(times)
        trans = np.zeros((m, 3))
        rots = np.tile([0.0, 0.0, 0.0, 1.0], (m, 1))
        ok = np.ones(m, dtype=bool)
        node = frame
        while node != ancestor:
            e_t, e_q, e_ok = self._edges[node].at(times, self.tolerance)
            trans = quat_rotate(e_q, trans) + e_t  # the edge after what is composed so far
            rots = normalised(quat_mul(e_q, rots))
            ok &= e_ok
            node = self._parent[node]
        return trans, rots, ok

    def lookup_many(self, target: str, source: str, times: F64) -> tuple[F64, F64, F64]:
        """``target <- source`` at each of ``times`` [s]: translations (m, 3), rotations (m, 4)
        and a mask of the stamps inside every edge's samples (within ``tolerance``)."""
        target, source = self._frame(target), self._frame(source)
        times = np.asarray(times, dtype=float)
        if target == source:
            m = len(times)
            return np.zeros((m, 3)), np.tile([0.0, 0.0, 0.0, 1.0], (m, 1)), np.ones(m, bool)
        up_s, up_t = self.chain(source), self.chain(target)
        common = next((f for f in up_s if f in set(up_t)), None)
        if common is None:
            known = ", ".join(sorted(self.frames)) or "none"
            raise TfMissing(
                f"no tf transform from frame '{source}' to frame '{target}' (tf frames: {known})"
            )
        a_t, a_q, a_ok = self._to_ancestor(source, common, times)
        b_t, b_q, b_ok = self._to_ancestor(target, common, times)
        inv_q = b_q * np.array([-1.0, -1.0, -1.0, 1.0])  # target <- common
        trans = quat_rotate(inv_q, a_t - b_t)
        return trans, normalised(quat_mul(inv_q, a_q)), a_ok & b_ok

    def lookup(self, target: str, source: str, t: float) -> Transform:
        """The transform taking points in ``source`` into ``target`` at stamp ``t`` [s]."""
        trans, rots, ok = self.lookup_many(target, source, np.array([float(t)]))
        if not ok[0]:
            raise TfExtrapolation(f"no tf '{source}' -> '{target}' at t={t:.3f} s")
        return Transform(trans[0], rots[0])


class FrameTrack:
    """The origin of ``frame`` at the sample stamps of the nearest moving edge above it.

    The robot from tf: ``frame`` is its base (base_link); the stamps are those of the first
    non-static edge on its chain (odom -> base_link), consumed in time order by :meth:`until`.
    """

    def __init__(self, tf: TfBuffer, frame: str) -> None:
        self.frame = frame
        stamps = np.zeros(0)
        for node in tf.chain(frame):
            stamps = tf.edge_stamps(node)
            if len(stamps):
                break
        if not len(stamps):
            raise TfMissing(f"tf frame '{frame}' never moves (no /tf samples on its chain)")
        self.stamps = stamps
        self._next = 0

    def until(self, t: float) -> F64:
        """The stamps not yet consumed that are at or before ``t``."""
        end = int(np.searchsorted(self.stamps, t, side="right"))
        out: F64 = self.stamps[self._next : end]
        self._next = max(self._next, end)
        return out
