"""First-order Taylor models with proven remainders: ``a(v) = a_0 + a_1 v + R`` over a domain of v.

A Taylor model of an array-valued function ``a(v)`` over a domain ``D`` of the variables v
holds its value ``c0`` at ``v = 0``, its exact first derivative ``c1`` (one trailing axis per
variable) and two proven numbers over the whole domain:

- ``dev >= sup_D |a(v) - c0|_F`` (how far the value moves), and
- ``rem >= sup_D |a(v) - c0 - c1 v|_F`` (the rest beyond first order; ``inf`` when unknown).

Sums and contractions propagate them by the product rule
``ab - a0 b0 - a0 b1 - a1 b0 = a0 (b - b0 - b1) + (a - a0 - a1) b0 + (a - a0)(b - b0)``
and Cauchy-Schwarz (``|einsum(a, b)|_F <= |a|_F |b|_F`` for every contraction of two
operands); the pinhole projection of (23) and its first three derivatives enter through
Taylor's theorem with closed-form bounds of the next derivative over the ball that holds
the point (:func:`pinhole`). Nothing is sampled: every ``dev`` and ``rem`` holds for every v of
the domain.

The domain is ``{|W v_y|_2 <= r} x {|v_phi|_inf <= s}``: a ball in a weighted metric for the
pose variables y (the equilibrium's ball of :func:`vfcert.certify.realloop.calibration.perturbation_bound`)
and a box for the calibration parameters phi.

References
----------
.. [1] The paper, eqs. (23), (30), (31) (the projection and the image Jacobian).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["TM", "Domain", "concat", "constant", "einsum", "embed", "inverse", "pinhole", "right_jacobian",
           "rotation_exp", "total", "variables"]


def _fro(x):
    return float(np.linalg.norm(np.ravel(x)))


@dataclass(frozen=True)
class Domain:
    """The variables' domain: ``|W y|_2 <= r`` for the first ``ny`` variables, ``|phi|_inf <= s`` for the rest.

    Attributes
    ----------
    W_inv : ndarray, shape (ny, ny)
        ``W^-1``: the ball is ``y = W^-1 z``, ``|z| <= r``.
    r : float
    s : float
    n_phi : int
    """

    W_inv: np.ndarray
    r: float
    s: float
    n_phi: int

    @property
    def ny(self) -> int:
        return self.W_inv.shape[0]

    @property
    def size(self) -> int:
        return self.ny + self.n_phi

    def linear_sup(self, c1) -> float:
        """A bound of ``sup_D |c1 v|_F`` (c1 with the variables on its last axis)."""
        C = np.asarray(c1).reshape(-1, self.size)
        out = 0.0
        if self.ny and self.r > 0:
            out += self.r * float(np.linalg.norm(C[:, :self.ny] @ self.W_inv, 2))
        if self.n_phi and self.s > 0:  # sup over the cube: each output's own sup (its row's 1-norm), or sqrt(m) |C|_2
            Cp = C[:, self.ny:]
            out += self.s * min(float(np.linalg.norm(np.abs(Cp).sum(axis=1))),
                                math.sqrt(self.n_phi) * float(np.linalg.norm(Cp, 2)))
        return out


@dataclass(frozen=True)
class TM:
    """A first-order Taylor model over a :class:`Domain` (see the module's docstring).

    Attributes
    ----------
    c0 : ndarray
    c1 : ndarray, shape c0.shape + (domain.size,)
    dev, rem : float
    domain : Domain
    """

    c0: np.ndarray
    c1: np.ndarray
    dev: float
    rem: float
    domain: Domain

    def _tight(self):
        d = min(self.dev, self.domain.linear_sup(self.c1) + self.rem)
        return TM(self.c0, self.c1, d, self.rem, self.domain)

    def __add__(self, other):
        o = other if isinstance(other, TM) else constant(other, self.domain)
        return TM(self.c0 + o.c0, self.c1 + o.c1, self.dev + o.dev, self.rem + o.rem, self.domain)._tight()

    def __neg__(self):
        return TM(-self.c0, -self.c1, self.dev, self.rem, self.domain)

    def __sub__(self, other):
        return self + (-(other if isinstance(other, TM) else constant(other, self.domain)))

    def __getitem__(self, idx):
        """A sub-array (leading axes only): the same bounds hold for a part."""
        return TM(self.c0[idx], self.c1[idx], self.dev, self.rem, self.domain)._tight()

    @property
    def T(self):
        """The transpose of a matrix model."""
        return TM(self.c0.T, np.swapaxes(self.c1, 0, 1), self.dev, self.rem, self.domain)

    def reshape(self, *shape):
        return TM(self.c0.reshape(*shape), self.c1.reshape(*shape, self.domain.size), self.dev, self.rem, self.domain)


def concat(models, axis):
    """Models joined along ``axis`` (a leading axis): ``|[a, b]|_F^2 = |a|_F^2 + |b|_F^2``."""
    dom = models[0].domain
    return TM(np.concatenate([m.c0 for m in models], axis=axis), np.concatenate([m.c1 for m in models], axis=axis),
              math.sqrt(sum(m.dev ** 2 for m in models)), math.sqrt(sum(m.rem ** 2 for m in models)), dom)._tight()


def embed(model, shape, where):
    """A model placed at ``where`` (a tuple of slices) in an array of zeros of ``shape``."""
    c0 = np.zeros(shape)
    c1 = np.zeros(tuple(shape) + (model.domain.size,))
    c0[where], c1[where] = model.c0, model.c1
    return TM(c0, c1, model.dev, model.rem, model.domain)


def total(models):
    """The sum of a list of models."""
    out = models[0]
    for m in models[1:]:
        out = out + m
    return out


def constant(x, domain):
    """A constant array as a Taylor model."""
    x = np.asarray(x, float)
    return TM(x, np.zeros(x.shape + (domain.size,)), 0.0, 0.0, domain)


def variables(domain, idx, coef, offset=None):
    """The affine model ``offset + sum_k coef[..., k] v[idx[k]]`` (exact: rem = 0)."""
    coef = np.asarray(coef, float)
    c0 = np.zeros(coef.shape[:-1]) if offset is None else np.asarray(offset, float)
    c1 = np.zeros(c0.shape + (domain.size,))
    c1[..., list(idx)] = coef
    return TM(c0, c1, math.inf, 0.0, domain)._tight()


def _mul(x, y):
    """``x * y`` for bounds, with ``0 * inf = 0`` (a rest that is multiplied by an exact zero does not count)."""
    return 0.0 if x == 0 or y == 0 else x * y


def _op(spec_a, spec_b, out, a0, shape_b):
    """The operator norm (Frobenius to Frobenius) of ``X -> einsum(spec, a0, X)``: the spectral norm of its matrix."""
    size = int(np.prod(shape_b)) if len(shape_b) else 1
    if size * max(a0.size, 1) > 4_000_000:  # too large to build: Cauchy-Schwarz
        return _fro(a0)
    basis = np.eye(size).reshape((size,) + tuple(shape_b))
    M = np.einsum(f"{spec_a},Y{spec_b}->Y{out}", a0, basis).reshape(size, -1)
    return float(np.linalg.norm(M, 2)) if M.size else 0.0


def einsum(spec, a, b):
    """The contraction ``einsum(spec, a, b)`` of two models (or a model and a constant array).

    The first-order part is exact; ``rem <= |a0| rem_b + rem_a |b0| + dev_a dev_b`` and
    ``dev <= |a0| dev_b + dev_a |b0| + dev_a dev_b``, with ``|a0|`` the operator norm of
    ``X -> einsum(spec, a0, X)`` (Frobenius to Frobenius), likewise ``|b0|``, and Cauchy-Schwarz
    for the product of the two deviations.
    """
    dom = a.domain if isinstance(a, TM) else b.domain
    a = a if isinstance(a, TM) else constant(a, dom)
    b = b if isinstance(b, TM) else constant(b, dom)
    ins, out = spec.split("->")
    sa, sb = ins.split(",")
    c0 = np.einsum(spec, a.c0, b.c0)
    c1 = np.einsum(f"{sa}Z,{sb}->{out}Z", a.c1, b.c0) + np.einsum(f"{sa},{sb}Z->{out}Z", a.c0, b.c1)
    na = _op(sa, sb, out, a.c0, b.c0.shape) if (b.rem or b.dev) and np.any(a.c0) else 0.0
    nb = _op(sb, sa, out, b.c0, a.c0.shape) if (a.rem or a.dev) and np.any(b.c0) else 0.0
    rem = _mul(na, b.rem) + _mul(a.rem, nb) + _mul(a.dev, b.dev)
    dev = _mul(na, b.dev) + _mul(a.dev, nb) + _mul(a.dev, b.dev)
    return TM(c0, c1, dev, rem, dom)._tight()


def inverse(M):
    """The inverse of a square matrix model: ``M^-1 = M0^-1 - M0^-1 M1 M0^-1 + R``.

    With ``m = |M0^-1|_2`` and ``m dev < 1``: ``|M^-1| <= m / (1 - m dev)``, so
    ``dev <= m^2 dev / (1 - m dev)`` and ``rem <= m^2 rem_M + m^3 dev^2 / (1 - m dev)``
    (from ``M^-1 - M0^-1 = -M0^-1 D M0^-1 + M0^-1 D M0^-1 D M^-1``, ``D = M - M0``).
    """
    Z = np.linalg.inv(M.c0)
    m = float(np.linalg.norm(Z, 2))  # |Z D M^-1|_F <= |Z|_2 |D|_F |M^-1|_2: the spectral norm is enough here
    if not m * M.dev < 1:
        raise ArithmeticError("the matrix may be singular over the domain")
    c1 = -np.einsum("ij,jkZ,kl->ilZ", Z, M.c1, Z)
    q = 1.0 - m * M.dev
    return TM(Z, c1, m * m * M.dev / q, m * m * M.rem + m ** 3 * M.dev ** 2 / q, M.domain)._tight()


def _pi_derivs(c):
    """The projection ``pi(c) = (x, y) / z`` and its derivatives of orders 1-3 at one point, in closed form."""
    x, y, z = c
    u = np.array([x / z, y / z])
    d1 = np.zeros((2, 3))
    d1[0, 0] = d1[1, 1] = 1 / z
    d1[:, 2] = -u / z
    d2 = np.zeros((2, 3, 3))
    d3 = np.zeros((2, 3, 3, 3))
    for a in range(2):
        d2[a, a, 2] = d2[a, 2, a] = -1 / z ** 2
        d2[a, 2, 2] = 2 * u[a] / z ** 2
        d3[a, a, 2, 2] = d3[a, 2, a, 2] = d3[a, 2, 2, a] = 2 / z ** 3
        d3[a, 2, 2, 2] = -6 * u[a] / z ** 3
    return u, d1, d2, d3


def _pi_sups(c0, s):
    """Sups over the ball ``|c - c0| <= s`` of ``|D^k pi|_F``, k = 1, 2, 3 (None if it reaches z = 0).

    With ``u = (x, y)/z``, ``|u| <= t = (|c0_xy| + s) / (z0 - s)``: ``|D pi|_F = sqrt(2 + |u|^2) / z``,
    ``|D^2 pi|_F = 2 sqrt(1 + |u|^2) / z^2``, ``|D^3 pi|_F = sqrt(24 + 36 |u|^2) / z^3``.
    """
    z_lo = c0[2] - s
    if not z_lo > 0:
        return None
    t = (math.hypot(c0[0], c0[1]) + s) / z_lo
    return (math.sqrt(2 + t * t) / z_lo, 2 * math.sqrt(1 + t * t) / z_lo ** 2,
            math.sqrt(24 + 36 * t * t) / z_lo ** 3)


def pinhole(c, order):
    """``D^order pi`` (order 0, 1 or 2) at a camera-frame point model c (shape (3,)), as a model.

    Taylor: ``g(c) = g(c0) + Dg(c0)[c - c0] + R``, ``|R| <= sup |D^2 g| dev_c^2 / 2`` over the
    ball of radius ``dev_c`` around ``c0``, so ``rem <= |Dg(c0)| rem_c + sup|D^2 g| dev_c^2 / 2`` and
    ``dev <= sup|Dg| dev_c``. For order 2 the rest is not bounded (``rem = inf``): it is only ever
    multiplied by a model that vanishes at v = 0.
    """
    d = _pi_derivs(c.c0)
    sups = _pi_sups(c.c0, c.dev)
    if sups is None:
        raise ArithmeticError("a feature point can reach the camera plane over the domain")
    g, dg = d[order], d[order + 1]
    c1 = np.einsum("...k,kZ->...Z", dg, c.c1)
    dev = sups[order] * c.dev
    rem = (_fro(dg) * c.rem + 0.5 * sups[order + 1] * c.dev ** 2) if order < 2 else math.inf
    return TM(g, c1, dev, rem, c.domain)._tight()


def _hats(coef):
    """``hat(coef[:, k])`` stacked on the last axis: (3, 3, k)."""
    out = np.zeros((3, 3, coef.shape[1]))
    for k in range(coef.shape[1]):
        e = coef[:, k]
        out[:, :, k] = np.array([[0, -e[2], e[1]], [e[2], 0, -e[0]], [-e[1], e[0], 0]])
    return out


def rotation_exp(domain, coef, theta_max):
    """``exp(hat(b))`` for ``b = coef v[:k]`` (coef (3, k)) with ``|b| <= theta_max`` over the domain.

    Rodrigues: ``exp(hat b) - I - hat b = (sin t / t - 1) hat b + (1 - cos t) / t^2 hat b^2``
    with ``|hat b|_F = sqrt(2) t``, ``|hat b^2|_F = sqrt(2) t^2``: ``rem <= sqrt(2) (t - sin t + 1 - cos t)``,
    ``dev <= sqrt(2) (sin t + 1 - cos t)`` at ``t = theta_max < pi / 2``.
    """
    t = float(theta_max)
    if not t < math.pi / 2:
        raise ArithmeticError("the rotation may leave the domain where its bounds hold")
    coef = np.asarray(coef, float)
    c1 = np.zeros((3, 3, domain.size))
    c1[:, :, :coef.shape[1]] = _hats(coef)
    r2 = math.sqrt(2)
    return TM(np.eye(3), c1, r2 * (math.sin(t) + 1 - math.cos(t)), r2 * (t - math.sin(t) + 1 - math.cos(t)),
              domain)._tight()


def right_jacobian(domain, coef, theta_max):
    """SO(3)'s right Jacobian ``J_r(b) = sum_k (-hat b)^k / (k + 1)!`` for ``b = coef v[:k]``, ``|b| <= theta_max``.

    ``|hat(b)^k|_F <= sqrt(2) t^k`` (k >= 1), so ``rem <= sqrt(2) ((e^t - 1 - t) / t - t / 2)``.
    """
    t = float(theta_max)
    coef = np.asarray(coef, float)
    c1 = np.zeros((3, 3, domain.size))
    c1[:, :, :coef.shape[1]] = -0.5 * _hats(coef)
    rem = math.sqrt(2) * ((math.expm1(t) - t) / t - t / 2) if t > 0 else 0.0
    return TM(np.eye(3), c1, math.inf, max(rem, 0.0), domain)._tight()
