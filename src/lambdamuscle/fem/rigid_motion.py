"""A prescribed rigid motion of a node set: the jaw's rotation about its hinge axis.

The nodes of ``where`` follow

    x(X, t) = R(theta(t)) (X - X0) + X0 + c(t),   so   u = R (X - X0) + X0 + c - X,

with R the rotation by the angle theta (rad, right-hand rule about the unit axis e) given by
Rodrigues' formula (exact for any angle, not linearised)

    R = I + sin(theta) K + (1 - cos(theta)) K^2,   K v = e x v,

X0 a point on the axis and c(t) an optional translation (m). On the Badin face the axis is
lateral, through the condyles (:data:`BADIN_CONDYLES`), and points to -y, so a positive
angle opens the jaw (the chin moves down and back; x points backwards, z up).

A :class:`RigidMotion` is a Dirichlet condition: :meth:`RigidMotion.dirichlet` gives one
:class:`~lambdamuscle.fem.boundary.Dirichlet` per displacement component whose field is the
component of u above, and a :class:`~lambdamuscle.SolidProblem` takes it in its
``dirichlet`` list as it is.

Badin face condyle estimate (:data:`BADIN_CONDYLES`, m): X0 = (0.150, 0, 0.135). The jaw
attachments (``face_jaw_attachments.txt``) cover the chin and the lateral surface of the
ramus up to its posterior-superior end, x <= 0.146 m, z <= 0.138 m, at |y| = 0.055 m; the
condyle sits just behind and at the height of that end, below the root of the zygomatic
arch, whose ligament attachments lie at z = 0.134-0.137 m. The lateral hinge axis through
both condyles then passes 0.150 m / 0.135 m in x / z. Checks against the literature on the
mandible's proportions: Bonwill's triangle (condyle to lower incisal point about 4 inches,
10 cm, in the dental anatomy literature): here 11 cm from the lower incisal edge behind the
lips (x = 0.055, z = 0.095 m, the lower lip's mucosal surface at the slit) to a condyle at
y = +-0.05 m; the Balkwill angle (between
Bonwill's triangle and the occlusal plane, about 26 deg): here 21 deg with a horizontal
occlusal plane. The estimate is good to about 1 cm; speech jaw rotations are of the order of
10 deg or less (Vatikiotis-Bateson & Ostry 1995, J. Phonetics 23: 101-117), so a 1 cm error
of the axis moves the incisors by about 1 cm * theta, under 2 mm.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from lambdamuscle.fem.boundary import BoundaryError, Dirichlet, Where

__all__ = ["BADIN_CONDYLES", "BADIN_JAW_AXIS", "NAMED_POINTS", "RigidMotion", "rotation_matrix",
           "expand_rigid_motions"]

#: the Badin face's hinge axis point (m): see the module docstring for where it comes from
BADIN_CONDYLES = (0.150, 0.0, 0.135)
#: the Badin face's lateral hinge axis, oriented so that a positive angle opens the jaw
BADIN_JAW_AXIS = (0.0, -1.0, 0.0)
#: named estimates a model file may give as ``point``
NAMED_POINTS = {"badin-condyles": BADIN_CONDYLES}

AngleSpec = float | Callable[[float], float] | Sequence[Sequence[float]]
TranslationSpec = Sequence[float] | Callable[[float], Sequence[float]] | Sequence[Sequence[float]]


def rotation_matrix(axis: Sequence[float], theta: float) -> np.ndarray:
    """Rodrigues' formula: the rotation by ``theta`` (rad) about the unit vector ``axis``."""
    e = np.asarray(axis, dtype=float)
    e = e / np.linalg.norm(e)
    k = np.array([[0.0, -e[2], e[1]], [e[2], 0.0, -e[0]], [-e[1], e[0], 0.0]])
    return np.eye(3) + np.sin(theta) * k + (1.0 - np.cos(theta)) * (k @ k)


def _finite(name: str, values) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise BoundaryError(f"{name} = {np.asarray(values).tolist()!r}: must be finite numbers "
                            "(NaN or infinity given)")
    return arr


def _table(name: str, rows, width: int) -> tuple[np.ndarray, np.ndarray]:
    """(times, values (n, width - 1)) of a piecewise-linear table [[t, v...], ...]."""
    arr = _finite(name, rows)
    if arr.ndim != 2 or arr.shape[1] != width or len(arr) == 0:
        raise BoundaryError(f"{name}: rows of {width} numbers [t, ...] expected, got shape "
                            f"{arr.shape}")
    t = arr[:, 0]
    if np.any(np.diff(t) <= 0.0):
        bad = int(np.flatnonzero(np.diff(t) <= 0.0)[0])
        raise BoundaryError(f"{name}: times must increase strictly; row {bad + 2} "
                            f"(t = {t[bad + 1]:g}) follows t = {t[bad]:g}")
    return t, arr[:, 1:]


@dataclass
class RigidMotion:
    """The nodes of ``where`` follow x = R(theta(t)) (X - point) + point + c(t) (module
    docstring). ``angle`` (rad): a number, a function of t or rows [[t, theta], ...]
    (piecewise linear, constant outside); ``translation`` (m): None, a 3-vector, a function
    of t giving one, or rows [[t, cx, cy, cz], ...]. ``axis`` need not be a unit vector."""

    where: Where
    point: Sequence[float]
    axis: Sequence[float]
    angle: AngleSpec = 0.0
    translation: TranslationSpec | None = None
    name: str = "rigid motion"
    _angle: Callable[[float], float] = field(init=False, repr=False)
    _shift: Callable[[float], np.ndarray] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.point = tuple(_finite(f"{self.name}: point", self.point).reshape(3).tolist())
        a = _finite(f"{self.name}: axis", self.axis).reshape(3)
        norm = float(np.linalg.norm(a))
        if norm == 0.0:
            raise BoundaryError(f"{self.name}: axis = {a.tolist()} has zero length; give the "
                                "direction of the rotation axis, e.g. [0, -1, 0]")
        self.axis = tuple((a / norm).tolist())
        self._angle = self._angle_signal(self.angle)
        self._shift = self._translation_signal(self.translation)

    def _angle_signal(self, spec) -> Callable[[float], float]:
        name = f"{self.name}: angle"
        if callable(spec):
            def theta(t: float, f=spec) -> float:
                v = float(f(t))
                if not np.isfinite(v):
                    raise BoundaryError(f"{name}({t:g}) = {v}: not finite")
                return v
            return theta
        if np.ndim(spec) == 0:
            v = float(_finite(name, spec))
            return lambda t: v
        t, v = _table(name, spec, 2)
        return lambda s: float(np.interp(s, t, v[:, 0]))

    def _translation_signal(self, spec) -> Callable[[float], np.ndarray]:
        name = f"{self.name}: translation"
        if spec is None:
            zero = np.zeros(3)
            return lambda t: zero
        if callable(spec):
            def c(t: float, f=spec) -> np.ndarray:
                return _finite(f"{name}({t:g})", f(t)).reshape(3)
            return c
        arr = _finite(name, spec)
        if arr.ndim == 1:
            if arr.shape != (3,):
                raise BoundaryError(f"{name}: a 3-vector or rows [t, cx, cy, cz] expected")
            return lambda t: arr
        t, v = _table(name, arr, 4)
        return lambda s: np.array([np.interp(s, t, v[:, i]) for i in range(3)])

    def theta(self, t: float) -> float:
        """The angle (rad) at time t."""
        return self._angle(float(t))

    def rotation(self, t: float) -> np.ndarray:
        return rotation_matrix(self.axis, self.theta(t))

    def shift(self, t: float) -> np.ndarray:
        """The translation c (m, (3,)) at time t."""
        return np.array(self._shift(float(t)), dtype=float).reshape(3)

    def displacement(self, x: np.ndarray, t: float) -> np.ndarray:
        """u (3, n) at reference points x (3, n): R (X - X0) + X0 + c - X."""
        x = np.asarray(x, dtype=float)
        x0 = np.asarray(self.point)[:, None]
        r = self.rotation(t)
        return r @ (x - x0) + x0 + self._shift(float(t))[:, None] - x

    def dirichlet(self) -> list[Dirichlet]:
        """The three Dirichlet conditions (one per component) of this motion."""
        return [Dirichlet(self.where, i, 0.0,
                          field=lambda x, t, i=i: self.displacement(x, t)[i])
                for i in range(3)]


def expand_rigid_motions(conditions: Sequence) -> list[Dirichlet]:
    """A Dirichlet list with each :class:`RigidMotion` replaced by its three conditions."""
    out: list[Dirichlet] = []
    for d in conditions:
        out += d.dirichlet() if isinstance(d, RigidMotion) else [d]
    return out
