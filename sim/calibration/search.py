"""An adversarial search for a calibration error that makes the loop unstable.

The objective is the growth rate of the linearised loop at the biased equilibrium of a
calibration error: ``max Re lambda(A)`` in continuous time and, with a camera,
``F log rho(frame map)`` beside it (both in 1/s; positive means unstable). The search
climbs it over the box in two stages:

1. **Vertex flips.** Coordinate ascent on the signs of the 27 layout coordinates and the
   three focal values ``-eps, 0, +eps``: from the first-order worst directions of the final
   pose error, first up the final tilt (a smoother landscape: the unstable vertices are
   among those that tilt the rest pose most) and then up the growth rate; and from random
   sign vectors (seeded) up the growth rate.
2. **Inside the box.** L-BFGS-B from the best vertex found, on the normalised box.

Every point is evaluated exactly as ``vfcert calibration --focal-error ... --layout-error``
does (Newton's equilibrium, the closed loop's Jacobian, its eigenvalues), so a positive
value found is a **witness**: that calibration error, reproducible on its own. A search
that finds none proves nothing, and the caller says so.

References
----------
.. [1] The paper, eqs. (32), (46); docs/theory.rst *Calibration errors*.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import minimize

from vfcert.errors import InvalidInputError, NotCertifiableError
from vfcert.lie import log
from vfcert.memo import Memo, key
from vfcert.sim.calibration.equilibrium import _spectral_radius, biased_equilibrium, closed_loop_jacobian

__all__ = ["WITNESS_MARGIN", "growth_rate", "search_box", "first_order_directions"]

# A positive growth rate below this is within the finite differences' error (~1e-8 of |A|): not called a witness
WITNESS_MARGIN = 1e-6


_EQUILIBRIA = Memo(4096)
_GROWTH = Memo(4096)
_DIRECTIONS = Memo(64)


def _equilibrium(p_d, R_d, features, focal_error, layout_error):
    """:func:`biased_equilibrium` of one calibration error, None when there is none near p_d.

    Memoised on every argument: the equilibrium does not depend on the gains, so the gain sets
    of a study share it, and a search that comes back to a vertex does not solve it again.
    """
    p_d = np.asarray(p_d, dtype=float)
    R_d = np.eye(3) if R_d is None else np.asarray(R_d, dtype=float)
    po = np.asarray(features, dtype=float)
    lay = None if layout_error is None else np.asarray(layout_error, dtype=float).reshape(po.shape)

    def solve():
        try:
            return biased_equilibrium(p_d, R_d, po, focal_error, lay)
        except (NotCertifiableError, InvalidInputError):
            return None
    return _EQUILIBRIA.get(key(p_d, R_d, po, float(focal_error), lay), solve)


def growth_rate(K_c, K_e, p_d, R_d, features, focal_error, layout_error, frame_rate=None, delay=0):
    """The loop's growth rate at the biased equilibrium of one calibration error (1/s; > 0: unstable).

    Parameters
    ----------
    K_c, K_e : ndarray, shape (6, 6)
    p_d : array_like, shape (3,)
    R_d : array_like, shape (3, 3)
    features : ndarray, shape (n, 3)
    focal_error : float
    layout_error : ndarray, shape (n, 3)
    frame_rate : float | None
    delay : int

    Returns
    -------
    dict | None
        ``growth_rate``, ``max_real_eigenvalue``, ``spectral_radius`` (with a camera), the
        equilibrium's pose error and residual; None when no equilibrium exists near p_d.
    """
    K_c, K_e = np.asarray(K_c, dtype=float), np.asarray(K_e, dtype=float)
    p_d = np.asarray(p_d, dtype=float)
    R_d = np.eye(3) if R_d is None else np.asarray(R_d, dtype=float)
    po = np.asarray(features, dtype=float)
    lay = None if layout_error is None else np.asarray(layout_error, dtype=float).reshape(po.shape)
    fr = None if frame_rate is None else float(frame_rate)
    # memoised on every argument, the gains included (a search comes back to vertices it has seen)
    k = key(K_c, K_e, p_d, R_d, po, float(focal_error), lay, fr, int(delay))
    rec = _GROWTH.get(k, lambda: _growth_rate(K_c, K_e, p_d, R_d, po, float(focal_error), lay, fr, int(delay)))
    return None if rec is None else dict(rec)


def _growth_rate(K_c, K_e, p_d, R_d, features, focal_error, layout_error, frame_rate, delay):
    """What :func:`growth_rate` memoises."""
    eq = _equilibrium(p_d, R_d, features, focal_error, layout_error)
    if eq is None:
        return None
    A, _, _ = closed_loop_jacobian(K_c, K_e, eq, features, focal_error, layout_error)
    if not np.all(np.isfinite(A)):
        return None
    mre = float(np.linalg.eigvals(A).real.max())
    out = {"max_real_eigenvalue": mre, "growth_rate": mre, "translation_error_mm": eq.translation_error_mm,
           "rotation_error_deg": eq.rotation_error_deg, "residual": eq.residual, "equilibrium": eq}
    if frame_rate is not None:
        rho = _spectral_radius(A, frame_rate, delay)
        out["spectral_radius"] = rho
        out["growth_rate"] = max(mre, float(frame_rate) * math.log(max(rho, 1e-300)))
    return out


def first_order_directions(p_d, R_d, features):
    """Layout sign vectors along which the first-order final pose error is largest (translation, rotation).

    Parameters
    ----------
    p_d : array_like, shape (3,)
    R_d : array_like, shape (3, 3)
    features : ndarray, shape (n, 3)

    Returns
    -------
    list of ndarray, shape (3 n,)
    """
    p_d = np.asarray(p_d, dtype=float)
    R_d = np.eye(3) if R_d is None else np.asarray(R_d, dtype=float)
    po = np.asarray(features, dtype=float)
    dirs = _DIRECTIONS.get(key(p_d, R_d, po), lambda: _first_order_directions(p_d, R_d, po))
    return [d.copy() for d in dirs]


def _first_order_directions(p_d, R_d, po):
    """What :func:`first_order_directions` memoises (they depend on the pose and the layout only)."""
    n = po.size
    S = np.zeros((6, n))
    base = biased_equilibrium(p_d, R_d, po)
    for j in range(n):
        d = np.zeros(n)
        d[j] = 1e-6
        eq = biased_equilibrium(p_d, R_d, po, layout_error=d.reshape(po.shape))
        S[:3, j] = (eq.p - base.p) / 1e-6
        S[3:, j] = log(eq.R @ base.R.T) / 1e-6
    dirs = []
    for block in (S[:3], S[3:]):
        _, _, Vt = np.linalg.svd(block)
        dirs += [np.sign(Vt[0]), np.sign(Vt[1])]
    return [np.where(d == 0, 1.0, d) for d in dirs]


class _Counter:
    """The objective over the normalised box ``u in [-1, 1]^(1 + 3n)``, counting and remembering."""

    def __init__(self, K_c, K_e, p_d, R_d, po, focal, layout, frame_rate, delay):
        self.args = (K_c, K_e, p_d, R_d, po)
        self.focal, self.layout, self.camera = focal, layout, (frame_rate, delay)
        self.evaluations, self.no_equilibrium = 0, 0
        self.best_value, self.best_u, self.best_record = -math.inf, None, None
        self.max_translation_mm, self.max_rotation_deg = 0.0, 0.0

    def __call__(self, u, key="growth_rate"):
        u = np.clip(np.asarray(u, float), -1.0, 1.0)
        K_c, K_e, p_d, R_d, po = self.args
        self.evaluations += 1
        rec = growth_rate(K_c, K_e, p_d, R_d, po, self.focal * u[0], (self.layout * u[1:]).reshape(po.shape),
                          *self.camera)
        if rec is None:
            self.no_equilibrium += 1
            return -math.inf
        self.max_translation_mm = max(self.max_translation_mm, rec["translation_error_mm"])
        self.max_rotation_deg = max(self.max_rotation_deg, rec["rotation_error_deg"])
        if rec["growth_rate"] > self.best_value:
            self.best_value, self.best_u, self.best_record = rec["growth_rate"], u.copy(), rec
        return rec[key]

    def tilt(self, u):
        """The final rotation error: a smoother landscape that leads to the unstable vertices."""
        return self(u, "rotation_error_deg")


def _ascend(obj, u, focal_levels, rng, passes):  # obj: u -> value to increase
    """Coordinate ascent over the vertex signs and the focal levels, from u."""
    val = obj(u)
    for _ in range(passes):
        improved = False
        for f in focal_levels:  # the focal value first: it moves the equilibrium most
            if f == u[0]:
                continue
            v = u.copy()
            v[0] = f
            got = obj(v)
            if got > val:
                u, val, improved = v, got, True
        for j in 1 + rng.permutation(u.size - 1):
            v = u.copy()
            v[j] = -v[j]
            got = obj(v)
            if got > val:
                u, val, improved = v, got, True
        if not improved:
            break
    return u, val


def search_box(K_c, K_e, p_d, R_d, features, focal, layout, frame_rate=None, delay=0, starts=4, seed=0,
               passes=3, local_iterations=15, directions=None):
    """Search the box ``|eps| <= focal``, ``|delta_ij| <= layout`` for the largest growth rate.

    Parameters
    ----------
    K_c, K_e : ndarray, shape (6, 6)
    p_d : array_like, shape (3,)
    R_d : array_like, shape (3, 3)
    features : ndarray, shape (n, 3)
    focal : float
        Largest relative focal-length error.
    layout : float
        Largest error of each layout coordinate [m].
    frame_rate : float | None
        A camera: its frame map's growth rate counts too.
    delay : int
        Latency in whole frames.
    starts : int
        Random sign vectors to start from, besides the first-order directions.
    seed : int
        Seed of the random starts and of the flip order.
    passes : int
        Largest number of sweeps over the coordinates per start.
    local_iterations : int
        L-BFGS-B iterations from the best vertex (0: none).
    directions : list of ndarray, optional
        The first-order directions (:func:`first_order_directions`), when already computed.

    Returns
    -------
    dict
        ``growth_rate`` (the largest found), ``focal_error`` and ``layout_error`` where it
        was found, ``record`` (its evaluation), ``evaluations``, ``starts``,
        ``no_equilibrium``, and the largest final pose errors met.
    """
    po = np.asarray(features, float)
    obj = _Counter(K_c, K_e, p_d, R_d, po, focal, layout, frame_rate, delay)
    rng = np.random.default_rng(seed)
    m = po.size
    focal_levels = [-1.0, 0.0, 1.0] if focal > 0 else [0.0]
    dirs = []
    if layout > 0:
        dirs = list(directions) if directions is not None else first_order_directions(p_d, R_d, po)
        start_signs = dirs + [rng.choice([-1.0, 1.0], size=m) for _ in range(int(starts))]
    else:
        start_signs = [np.zeros(m)]
    n_starts = 0
    for sgn in start_signs:
        for f in (focal_levels if layout > 0 and len(focal_levels) > 1 else focal_levels[:1]):
            if f == 0.0 and len(focal_levels) > 1:
                continue  # the ascent tries 0 itself
            u0 = np.concatenate([[f], sgn])
            n_starts += 1
            if layout > 0:
                if n_starts <= 2 * len(dirs):  # a first-order direction: to the largest tilt first, then up the growth
                    u0, _ = _ascend(obj.tilt, u0, focal_levels, rng, 2)
                _ascend(obj, u0, focal_levels, rng, passes)
            else:
                for g in focal_levels:
                    obj(np.concatenate([[g], sgn]))
    if local_iterations and obj.best_u is not None and (focal > 0 or layout > 0):
        free = np.array([focal > 0] + [layout > 0] * m)
        u_best = obj.best_u.copy()

        def neg(x):
            u = u_best.copy()
            u[free] = x
            v = obj(u)
            return 1e6 if not math.isfinite(v) else -v
        minimize(neg, u_best[free], method="L-BFGS-B", bounds=[(-1.0, 1.0)] * int(free.sum()),
                 options={"maxiter": int(local_iterations), "eps": 1e-7})
    u = obj.best_u
    return {"growth_rate": obj.best_value, "focal_error": None if u is None else float(focal * u[0]),
            "layout_error": None if u is None else (layout * u[1:]).reshape(po.shape),
            "record": obj.best_record, "evaluations": obj.evaluations, "starts": n_starts,
            "no_equilibrium": obj.no_equilibrium, "max_translation_error_mm": obj.max_translation_mm,
            "max_rotation_error_deg": obj.max_rotation_deg, "seed": int(seed)}
