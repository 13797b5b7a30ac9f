"""The real loop's linearisation error exactly, and its sampled supremum on a level set (not a proof).

``n = e~_e - e_e`` of (32) at given control and estimation errors, through the camera model
(:mod:`vfcert.camera`); seeded samples of the level set ``S_c = {V <= c}`` of Theorem 2's
storage (42); and the largest ``|n| / |e_e|`` found on it, a lower bound of the supremum. The
proven bounds are in :mod:`vfcert.certify.realloop.proof`.

References
----------
.. [1] The paper, eqs. (22)-(23), (25)-(26), (30)-(32), (42); docs/theory.rst *The real loop*.
"""

from __future__ import annotations

import math

import numpy as np

from vfcert.lie import e_R, exp, phi
from vfcert.camera import feature_points_camera, measured_estimation_error, project
from vfcert.memo import Memo, key

__all__ = ["linearisation_error", "sampled_n_ratio", "sample_level_set", "storage", "lengths_to_errors",
           "errors_to_lengths"]


def storage(p_ec, R_ec, p_ee, R_ee):
    """Theorem 2's storage (42): ``|p_ec|^2/2 + phi(R_ec) + |p_ee|^2/2 + phi(R_ee)``, batched."""
    return (0.5 * np.sum(np.square(p_ec), -1) + phi(R_ec) + 0.5 * np.sum(np.square(p_ee), -1) + phi(R_ee))


def linearisation_error(p_ec, w_ec, p_ee, w_ee, p_d, R_d, features, lam=800.0):
    """The exact ``n = e~_e - e_e`` of (32) at errors ``(p_ec, exp(w_ec))``, ``(p_ee, exp(w_ee))``.

    Parameters
    ----------
    p_ec, w_ec, p_ee, w_ee : array_like, shape (N, 3)
        Control and estimation errors: ``p_bar = p_d + p_ec``, ``R_bar = exp(w_ec) R_d``,
        ``p = p_bar + p_ee``, ``R = R_bar exp(w_ee)``.
    p_d : array_like, shape (3,)
    R_d : array_like, shape (3, 3)
    features : array_like, shape (n, 3)
        The target's points in its own frame.
    lam : float
        Focal length [px] (n does not depend on it).

    Returns
    -------
    n, e_e : ndarray, shape (N, 6)
    """
    p_d, R_d = np.asarray(p_d, float), np.asarray(R_d, float)
    Rb = exp(np.asarray(w_ec, float)) @ R_d
    pb = p_d + np.asarray(p_ec, float)
    Ree = exp(np.asarray(w_ee, float))
    f = project(feature_points_camera(pb + p_ee, Rb @ Ree, features), lam)
    e_tilde, _, _ = measured_estimation_error(f, pb, Rb, features, lam)
    e_e = np.concatenate([np.asarray(p_ee, float), e_R(Ree)], -1)
    return e_tilde - e_e, e_e


def lengths_to_errors(x):
    """Rows of the 12 lengths ``(p_ec, u_ec a_ec, p_ee, u_ee a_ee)`` -> ``(p_ec, w_ec, p_ee, w_ee)``.

    ``u = 2 sin(theta/2)`` is ``|R - I|``; the rotation vectors are ``theta a``.
    """
    def rot(v):
        u = np.linalg.norm(v, axis=1)
        th = 2 * np.arcsin(np.minimum(u / 2, 1.0))
        return v / np.maximum(u, 1e-300)[:, None] * th[:, None]
    return x[:, 0:3], rot(x[:, 3:6]), x[:, 6:9], rot(x[:, 9:12])


def errors_to_lengths(p_ec, w_ec, p_ee, w_ee):
    """One error ``(p_ec, w_ec, p_ee, w_ee)`` -> its 12 lengths (the inverse of :func:`lengths_to_errors`)."""
    def u(w):
        th = np.linalg.norm(w)
        return w / th * 2 * math.sin(th / 2) if th > 0 else np.zeros(3)
    return np.concatenate([p_ec, u(w_ec), p_ee, u(w_ee)])


def sample_level_set(c, N, rng):
    """N points of ``S_c`` (uniform in the ball of the four lengths, random axes), as ``(p_ec, w_ec, p_ee, w_ee)``."""
    x = rng.normal(size=(N, 12))
    x /= np.linalg.norm(x, axis=1)[:, None]
    x *= rng.uniform(0, 1, size=(N, 1)) ** (1 / 12) * math.sqrt(2 * c)
    return lengths_to_errors(x)


_N_RATIOS = Memo(256)


def sampled_n_ratio(c, p_d, R_d, features, samples=4000, seed=0, refine=8):
    """The largest ``|n| / |e_e|`` found on ``S_c``: a sampled supremum, a lower bound (not a proof).

    Samples the level set, then climbs from the ``refine`` best points by random local steps
    that stay in it. It does not depend on the gains: a study's gain sets at one pose share
    it, once per level (a memo keyed on every argument).

    Returns
    -------
    ratio : float
    point : tuple of four ndarray, shape (3,)
        ``(p_ec, w_ec, p_ee, w_ee)`` where it was found.
    """
    p_d, R_d, features = (np.asarray(a, dtype=float) for a in (p_d, R_d, features))
    k = key(float(c), p_d, R_d, features, int(samples), int(seed), int(refine))
    ratio, point = _N_RATIOS.get(k, lambda: _sampled_n_ratio(float(c), p_d, R_d, features, samples, seed, refine))
    return ratio, tuple(v.copy() for v in point)


def _sampled_n_ratio(c, p_d, R_d, features, samples, seed, refine):
    """What :func:`sampled_n_ratio` memoises."""
    rng = np.random.default_rng(seed)
    pts = sample_level_set(c, samples, rng)
    n, e = linearisation_error(*pts, p_d, R_d, features)
    r = np.linalg.norm(n, axis=1) / np.maximum(np.linalg.norm(e, axis=1), 1e-300)
    best = np.argsort(r)[-refine:]
    x = np.concatenate(pts, 1)[best]
    val = r[best]
    step = 0.3 * math.sqrt(2 * c)
    for _ in range(40):
        y = x + rng.normal(size=x.shape) * step
        V = storage(y[:, 0:3], exp(y[:, 3:6]), y[:, 6:9], exp(y[:, 9:12]))
        ok = V <= c
        n, e = linearisation_error(y[:, 0:3], y[:, 3:6], y[:, 6:9], y[:, 9:12], p_d, R_d, features)
        ry = np.linalg.norm(n, axis=1) / np.maximum(np.linalg.norm(e, axis=1), 1e-300)
        better = ok & (ry > val)
        x[better], val[better] = y[better], ry[better]
        step *= 0.9
    k = int(np.argmax(val))
    return float(val[k]), tuple(x[k, a:a + 3].copy() for a in (0, 3, 6, 9))

