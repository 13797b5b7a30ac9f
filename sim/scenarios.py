"""Target motions: the paper's Section 6, worst-case, sinusoid, static, and CSV trajectories.

A scenario gives, at time t, the object's pose ``(p_wo, R_wo)`` and body velocity
``V_wo = [v_wo; w_wo]`` (10), batched over a leading axis of size N (or 1, which
broadcasts), and the times where the velocity jumps (``breakpoints``) so the
integrator can split there.

References
----------
.. [1] The paper, Section 6; docs/theory.rst.
"""

from __future__ import annotations

from dataclasses import dataclass
import os

import numpy as np
from numpy.typing import ArrayLike

from vfcert.errors import InvalidInputError
from vfcert.validate import as_positive
from vfcert.lie import exp, right_jacobian, se3_exp, se3_log

__all__ = ["SCENARIOS", "make_scenario", "Scenario", "PaperScenario", "ConstantTwistScenario", "SinusoidScenario",
           "StaticScenario", "TrajectoryScenario", "worst_case_direction", "worst_case",
           "load_trajectory_csv", "MAX_TRAJECTORY_ROWS", "MAX_TRAJECTORY_BYTES"]


class Scenario:
    """Interface: ``state(t) -> (p_wo (N,3), R_wo (N,3,3), V_wo (N,6))``."""

    name = "scenario"
    duration = 8.0
    breakpoints: tuple[float, ...] = ()
    moving_until: float | None = None  # time after which the target is static (settling time), if any

    def state(self, t: float, left: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pose and body velocity at t; ``left`` gives the left limit at a breakpoint.

        Parameters
        ----------
        t : float
            Time [s].
        left : bool
            The limit from the left at a breakpoint (where the velocity jumps).

        Returns
        -------
        p_wo : ndarray, shape (N, 3)
        R_wo : ndarray, shape (N, 3, 3)
        V_wo : ndarray, shape (N, 6)
            Body velocity, translation then rotation.
        """
        raise NotImplementedError

    def states(self, ts: ArrayLike, left: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`state` at many times: arrays with leading axes (len(ts), N).

        Parameters
        ----------
        ts : array_like, shape (T,)
            Times [s].
        left : bool
            Left limits at breakpoints.
        """
        out = [self.state(float(t), left) for t in np.asarray(ts, dtype=float).ravel()]
        return (np.stack([o[0] for o in out]), np.stack([o[1] for o in out]), np.stack([o[2] for o in out]))

    def params(self):
        return {"name": self.name, "duration": self.duration}


@dataclass
class PaperScenario(Scenario):
    """Section 6: sinusoidal motion on 0 <= t < 4, static on 4 <= t <= 8 (docs/theory.rst *The Section 6 scenario*).

    Parameters
    ----------
    duration : float
        Length of the run [s]; the target is static after 4 s.
    """

    duration: float = 8.0
    name = "paper"
    breakpoints = (4.0,)
    moving_until = 4.0

    def state(self, t, left=False):
        if t < 4.0 or (left and t == 4.0):
            s, c = np.sin(2 * np.pi * t), np.cos(2 * np.pi * t)
            p = np.array([0.25 * s, 0.25 * s, 1 + 0.25 * s])
            pdot = 0.5 * np.pi * c * np.ones(3)
            xi = np.pi / 8 * np.array([s, c, c])
            xidot = np.pi / 8 * 2 * np.pi * np.array([c, -s, -s])
        else:
            p, pdot = np.array([0.0, 0.0, 1.0]), np.zeros(3)
            xi, xidot = np.array([0.0, np.pi / 8, np.pi / 8]), np.zeros(3)
        R = exp(xi)
        V = np.concatenate([R.T @ pdot, right_jacobian(xi) @ xidot])
        return p[None], R[None], V[None]

    def states(self, ts, left=False):
        ts = np.asarray(ts, dtype=float)
        moving = (ts < 4.0) | (left & (ts == 4.0))
        s, c = np.sin(2 * np.pi * ts) * moving, np.cos(2 * np.pi * ts)
        one = np.ones_like(ts)
        p = np.stack([0.25 * s, 0.25 * s, 1 + 0.25 * s], -1)
        pdot = (0.5 * np.pi * c * moving)[:, None] * np.ones(3)
        xi = np.where(moving[:, None], np.pi / 8 * np.stack([s, c, c], -1),
                      np.array([0.0, np.pi / 8, np.pi / 8]) * one[:, None])
        xidot = (np.pi ** 2 / 4 * moving)[:, None] * np.stack([c, -s, -s], -1)
        R = exp(xi)
        V = np.concatenate([np.einsum("tji,tj->ti", R, pdot),
                            np.einsum("tij,tj->ti", right_jacobian(xi), xidot)], -1)
        return p[:, None], R[:, None], V[:, None]

    def params(self):
        return {"name": self.name, "duration": self.duration, "switch_time": 4.0}


@dataclass
class ConstantTwistScenario(Scenario):
    """Constant body velocity ``V_wo = twist`` from pose ``(p0, R0)``: exact SE(3) flow.

    Parameters
    ----------
    twist : array_like, shape (6,) or (N, 6)
        Body velocity [m/s, rad/s], one per batched run.
    duration : float
        Length of the run [s].
    p0 : array_like, shape (3,) or (N, 3), optional
        Start position; default ``(0, 0, 1)``.
    R0 : array_like, shape (3, 3) or (N, 3, 3), optional
        Start rotation; default the identity.
    name : str
        The scenario's name in results.
    eps : float | None
        The twist's size, when it is a worst-case twist (:func:`worst_case`).
    """

    twist: np.ndarray
    duration: float = 8.0
    p0: np.ndarray | None = None
    R0: np.ndarray | None = None
    name: str = "constant-twist"
    eps: float | None = None  # the size of a worst-case twist, when it is one

    def __post_init__(self):
        self.twist = np.atleast_2d(np.asarray(self.twist, dtype=float))
        N = self.twist.shape[0]
        self.p0 = np.broadcast_to(np.array([0, 0, 1.0]) if self.p0 is None else self.p0, (N, 3)).copy()
        self.R0 = np.broadcast_to(np.eye(3) if self.R0 is None else self.R0, (N, 3, 3)).copy()

    def state(self, t, left=False):
        dR, dp = se3_exp(t * self.twist)
        return (self.p0 + np.einsum("nij,nj->ni", self.R0, dp), self.R0 @ dR, self.twist)

    def states(self, ts, left=False):
        ts = np.asarray(ts, dtype=float)
        dR, dp = se3_exp(ts[:, None, None] * self.twist[None])
        T = len(ts)
        return (self.p0[None] + np.einsum("nij,tnj->tni", self.R0, dp),
                np.einsum("nij,tnjk->tnik", self.R0, dR),
                np.broadcast_to(self.twist, (T,) + self.twist.shape).copy())

    def params(self):
        return {"name": self.name, "duration": self.duration, "twist": self.twist.tolist()}


def worst_case_direction(K_mat):
    """Top right singular vector of ``K^-1 E0`` and the gain it attains (docs/theory.rst *The linear floor*)."""
    from vfcert.certify.model import E0
    K_mat = np.asarray(K_mat, dtype=float)
    U, s, Vt = np.linalg.svd(np.linalg.solve(K_mat, E0()))
    v = Vt[0]
    return (v if v[np.argmax(np.abs(v))] > 0 else -v), float(s[0])


def worst_case(K_mats: ArrayLike, eps: float = 0.05, duration: float = 8.0) -> ConstantTwistScenario:
    """Constant target twist ``eps v1`` per gain set (batched over K_mats (N,12,12)).

    Parameters
    ----------
    K_mats : array_like, shape (12, 12) or (N, 12, 12)
        Closed-loop matrices K (eq. 38), one per gain set.
    eps : float
        Twist magnitude [m/s, rad/s].
    duration : float
        Length of the run [s].

    Returns
    -------
    ConstantTwistScenario
        Along each gain set's worst direction ``v1`` (:func:`worst_case_direction`).
    """
    K_mats = np.asarray(K_mats).reshape(-1, 12, 12)
    twists = np.array([eps * worst_case_direction(Km)[0] for Km in K_mats])
    sc = ConstantTwistScenario(twists, duration=duration, name="worst-case")
    sc.eps = eps
    return sc


@dataclass
class SinusoidScenario(Scenario):
    """Translation ``p0 + amplitude sin(2 pi f t) axis`` (world frame), fixed rotation.

    Parameters
    ----------
    axis : array_like, shape (3,), optional
        Direction of motion; default x.
    amplitude : float
        [m].
    frequency : float
        [Hz].
    duration : float
        Length of the run [s].
    """

    axis: np.ndarray | None = None
    amplitude: float = 0.1
    frequency: float = 0.5
    duration: float = 8.0
    name = "sinusoid"

    def __post_init__(self):
        a = np.array([1.0, 0, 0]) if self.axis is None else np.asarray(self.axis, dtype=float)
        if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) == 0:
            raise InvalidInputError("sinusoid axis must be a finite non-zero 3-vector")
        self.axis = a / np.linalg.norm(a)

    def state(self, t, left=False):
        w = 2 * np.pi * self.frequency
        p = np.array([0, 0, 1.0]) + self.amplitude * np.sin(w * t) * self.axis
        v = self.amplitude * w * np.cos(w * t) * self.axis
        return p[None], np.eye(3)[None], np.concatenate([v, np.zeros(3)])[None]

    def params(self):
        return {"name": self.name, "duration": self.duration, "axis": self.axis.tolist(),
                "amplitude": self.amplitude, "frequency": self.frequency}


@dataclass
class StaticScenario(Scenario):
    """The target at rest at the paper's final pose: Theorem 1's setting (V_wo = 0).

    Parameters
    ----------
    duration : float
        Length of the run [s].
    """

    duration: float = 8.0
    name = "static"

    def state(self, t, left=False):
        return (np.array([[0, 0, 1.0]]), exp(np.array([0, np.pi / 8, np.pi / 8]))[None],
                np.zeros((1, 6)))

    def states(self, ts: ArrayLike, left: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`state` at many times: the one pose evaluated once and repeated (the same numbers).

        Parameters
        ----------
        ts : array_like, shape (T,)
            Times [s].
        left : bool
            Left limits at breakpoints (there are none).
        """
        n = np.asarray(ts, dtype=float).ravel().size
        if type(self).state is not StaticScenario.state or n == 0:  # a subclass that moves, or nothing to repeat
            return super().states(ts, left)
        p, R, V = self.state(0.0)
        return np.repeat(p[None], n, axis=0), np.repeat(R[None], n, axis=0), np.repeat(V[None], n, axis=0)


class TrajectoryScenario(Scenario):
    """Time-stamped poses interpolated on SE(3): constant body twist between samples."""

    name = "trajectory"

    def __init__(self, t, p, R, source=""):
        self.t, self.p, self.R, self.source = t, p, R, source
        self.duration = float(t[-1])
        self.breakpoints = tuple(float(x) for x in t[1:-1])
        dR = np.einsum("nji,njk->nik", R[:-1], R[1:])
        dp = np.einsum("nji,nj->ni", R[:-1], p[1:] - p[:-1])
        self.twists = se3_log(dR, dp) / np.diff(t)[:, None]

    def state(self, t, left=False):
        k = int(np.clip(np.searchsorted(self.t, t, side="left" if left else "right") - 1, 0, len(self.t) - 2))
        dR, dp = se3_exp((t - self.t[k]) * self.twists[k])
        return ((self.p[k] + self.R[k] @ dp)[None], (self.R[k] @ dR)[None], self.twists[k][None])

    def params(self):
        return {"name": self.name, "duration": self.duration, "source": self.source,
                "samples": int(len(self.t))}


MAX_TRAJECTORY_ROWS = 100_000
"""Most poses read from a trajectory CSV (100,000 rows: 100 s at 1 kHz)."""
MAX_TRAJECTORY_BYTES = 8 << 20
"""Most bytes read from a trajectory CSV (100,000 rows of eight numbers in full precision fit)."""


def load_trajectory_csv(path: str | os.PathLike) -> TrajectoryScenario:
    """Read ``t,x,y,z,rx,ry,rz`` (rotation vector) or ``t,x,y,z,qw,qx,qy,qz`` rows.

    A header row is allowed; times must start at 0 and strictly increase.  At most
    :data:`MAX_TRAJECTORY_ROWS` rows and :data:`MAX_TRAJECTORY_BYTES` bytes are read.

    Parameters
    ----------
    path : str or path-like
        The CSV file.

    Returns
    -------
    TrajectoryScenario
    """
    from vfcert.io import read_bounded
    from vfcert.readers import number_rows
    data = read_bounded(path, "trajectory file", limit=MAX_TRAJECTORY_BYTES)  # a FIFO or a device is refused
    rows = number_rows(data, f"trajectory {path}", "a trajectory file", error=InvalidInputError,
                       max_bytes=MAX_TRAJECTORY_BYTES, max_rows=MAX_TRAJECTORY_ROWS, header=True)
    if len(rows) < 2:
        raise InvalidInputError(f"trajectory {path}: need at least two time-stamped poses")
    width = {len(r) for r in rows}
    if width not in ({7}, {8}):
        raise InvalidInputError(f"trajectory {path}: every row must have 7 columns (t,x,y,z,rx,ry,rz) "
                                f"or 8 (t,x,y,z,qw,qx,qy,qz); found {sorted(width)}")
    data = np.array(rows, dtype=float)
    if not np.all(np.isfinite(data)):
        raise InvalidInputError(f"trajectory {path}: non-finite value")
    t = data[:, 0]
    if t[0] != 0 or np.any(np.diff(t) <= 0):
        raise InvalidInputError(f"trajectory {path}: times must start at 0 and strictly increase")
    if data.shape[1] == 7:
        R = exp(data[:, 4:7])
    else:
        q = data[:, 4:8]
        nq = np.linalg.norm(q, axis=1)
        if np.any(np.abs(nq - 1) > 1e-6):
            raise InvalidInputError(f"trajectory {path}: quaternions must have unit norm")
        from scipy.spatial.transform import Rotation
        R = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
    return TrajectoryScenario(t, data[:, 1:4], R, source=str(path))


def _needs_K(name, K_mat):
    if K_mat is None:
        raise InvalidInputError(f"scenario {name!r} depends on the gains: give K_mat (the K of (47))")
    return np.asarray(K_mat, dtype=float)


# name -> (factory(K_mat, duration, eps), one-line description): the one table the
# command line, the report and the notebook API share
SCENARIOS = {
    "paper": (lambda K_mat, duration, eps: PaperScenario(duration=duration),
              "Section 6: sinusoidal target motion for 4 s, then at rest"),
    "worst-case": (lambda K_mat, duration, eps: worst_case(_needs_K("worst-case", K_mat), eps=eps,
                                                           duration=duration),
                   "constant target twist eps v1, v1 the top right singular vector of K^-1 E0"),
    "sinusoid": (lambda K_mat, duration, eps: SinusoidScenario(duration=duration),
                 "translation 0.1 sin(pi t) along x, fixed rotation"),
    "static": (lambda K_mat, duration, eps: StaticScenario(duration=duration),
               "the target at rest at the paper's final pose (Theorem 1's setting)"),
}
"""The scenario registry: name -> (factory, description) for ``vfcert simulate --scenario``."""


EPS_MAX = 1e3  # the worst-case twist [m/s, rad/s]: beyond it the target's pose overflows in seconds


def make_scenario(name: str = "paper", K_mat: ArrayLike | None = None, duration: float | None = None,
                  eps: float = 0.02) -> Scenario:
    """A scenario from :data:`vfcert.sim.scenarios.SCENARIOS` by name.

    Parameters
    ----------
    name : str
    K_mat : array_like (12, 12) or (N, 12, 12), optional
        The closed-loop K (47); needed by ``worst-case``.
    duration : float | None
        Seconds (default 8).
    eps : float
        Size of the worst-case twist (> 0).
    """
    if name not in SCENARIOS:
        raise InvalidInputError(f"unknown scenario {name!r}; choose one of {', '.join(SCENARIOS)}")
    duration = 8.0 if duration is None else as_positive(duration, "duration [s]")
    eps = as_positive(eps, "eps (worst-case twist size)")
    if eps > EPS_MAX:
        raise InvalidInputError(f"eps = {eps:g} is outside the range vfcert accepts (<= {EPS_MAX:g} m/s or rad/s)")
    return SCENARIOS[name][0](K_mat, duration, eps)
