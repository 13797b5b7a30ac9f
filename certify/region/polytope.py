"""One gain set for a region of reference positions: Theorem 2 and F_min over a polytope, exactly.

γ depends on p_d only through ``B(p_d)``.  With ``X = R1 K_e R1^T``, ``s = 1 + 1/γ^2`` and
``Y = X - (s/2) I``, ``P(γ) >= 0`` iff ``Y > 0`` (no p_d in it) and
``K_c >= B(-p)^T C B(-p) =: F(p)`` with ``C = (1 + s)/2 I + (s^2/4) Y^-1 > 0`` (a Schur
complement; ``B(p)^-1 = B(-p)``).  For every v, ``v^T F(p) v = |C^{1/2} B(-p) v|^2`` is
convex in p (B is affine in p), so ``{p : K_c >= F(p)}`` is an intersection of convex sets:
**Theorem 2 holds at every p_d of a polytope iff it holds at its vertices**, and its γ over
the polytope is the largest vertex γ.  Likewise ``v^T K(p) v = |Kd^{1/2} M(p) v|^2`` with M
affine in p, so ``lambda_max(K(p))`` is convex and F_min over the polytope is its value at the
worst vertex.  Proof in ``docs/theory.rst`` (*A region of reference positions*).

The weighted storage has no such argument (with a common α the p-quadratic part of
``sym(W K(p))`` is convex in p, the wrong way for a vertex argument): it is not offered for
regions.  The linear floor over a region is not a vertex quantity; :func:`linear_floor_sampled`
takes its maximum on a grid and says so.
"""

from __future__ import annotations

from dataclasses import dataclass
import itertools
import json
import math

import numpy as np

from vfcert.errors import InvalidInputError, NotCertifiableError
from vfcert.validate import Z_MIN, as_pose_position
from vfcert.certify.checks import classify_invariance, lambda_min, round_up_verified
from vfcert.certify.kinds.linear import gamma_linear
from vfcert.certify.kinds.theorem2 import gamma_theorem2
from vfcert.certify.model import K, P

__all__ = ["Region", "RegionCertificate", "box_region", "polytope_region", "load_region", "certify_region",
           "linear_floor_sampled", "MAX_VERTICES"]

MAX_VERTICES = 64


@dataclass(frozen=True, eq=False)
class Region:
    """A convex polytope of reference positions, given by its vertices.

    Attributes
    ----------
    vertices : ndarray (n, 3)
    box : tuple | None
        ``(xmin, xmax, ymin, ymax, zmin, zmax)`` when the region is a box.
    """

    vertices: np.ndarray
    box: tuple | None = None

    def record(self) -> dict:
        """How a gain file records the region."""
        if self.box is not None:
            return {"box": [float(v) for v in self.box]}
        return {"vertices": self.vertices.tolist()}

    @property
    def center(self) -> np.ndarray:
        return self.vertices.mean(axis=0)

    def grid(self, n: int = 5) -> np.ndarray:
        """Points of the region: an n^3 grid of the box, or barycentric samples of a polytope."""
        if self.box is not None:
            axes = [np.linspace(self.box[2 * i], self.box[2 * i + 1], n) for i in range(3)]
            return np.array(list(itertools.product(*axes)))
        rng = np.random.default_rng(0)
        w = rng.dirichlet(np.ones(len(self.vertices)), size=n ** 3)
        return np.vstack([self.vertices, w @ self.vertices])


def box_region(bounds) -> Region:
    """The box ``[xmin, xmax] x [ymin, ymax] x [zmin, zmax]`` (a degenerate side is allowed)."""
    try:
        b = [float(v) for v in bounds]
    except (TypeError, ValueError):
        raise InvalidInputError(f"--region takes six numbers XMIN XMAX YMIN YMAX ZMIN ZMAX, got {bounds!r}") from None
    if len(b) != 6 or not all(math.isfinite(v) for v in b):
        raise InvalidInputError(f"--region takes six finite numbers XMIN XMAX YMIN YMAX ZMIN ZMAX, got {bounds!r}")
    for i, axis in enumerate("xyz"):
        if b[2 * i] > b[2 * i + 1]:
            raise InvalidInputError(f"--region: {axis}min = {b[2 * i]:g} > {axis}max = {b[2 * i + 1]:g} (an inverted box)")
    if b[4] <= 0 or b[4] < Z_MIN:
        raise InvalidInputError(f"--region: zmin = {b[4]:g} reaches the camera's plane; every point must have z >= {Z_MIN:g} m")
    vertices = np.array(sorted(set(itertools.product(b[0:2], b[2:4], b[4:6]))), dtype=float)
    for v in vertices:
        as_pose_position(v, "--region vertex")
    return Region(vertices, tuple(b))


def polytope_region(vertices) -> Region:
    """A convex polytope from its vertices: every point listed must be a vertex of the hull."""
    from scipy.spatial import ConvexHull, QhullError
    try:
        V = np.array(vertices, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError("a polytope's vertices must be a list of [x, y, z]") from None
    if V.ndim != 2 or V.shape[1] != 3 or not 4 <= len(V) <= MAX_VERTICES or not np.all(np.isfinite(V)):
        raise InvalidInputError(f"a polytope needs 4 to {MAX_VERTICES} finite vertices [x, y, z], got shape {V.shape}")
    for v in V:
        as_pose_position(v, "polytope vertex")
    try:
        hull = ConvexHull(V)
    except QhullError:
        raise InvalidInputError("the polytope is degenerate (its vertices lie in a plane); give a solid one, "
                                "or a box with --region") from None
    scale = np.ptp(V, axis=0).max()
    if hull.volume <= 1e-12 * scale ** 3:
        raise InvalidInputError("the polytope is degenerate (no volume)")
    extra = sorted(set(range(len(V))) - set(hull.vertices))
    if extra:
        raise InvalidInputError(f"the polytope is not convex as given: point(s) {', '.join(map(str, extra))} lie "
                                "inside the hull of the others; list the vertices of a convex polytope")
    return Region(V)


def load_region(path) -> Region:
    """A polytope from a JSON file ``{"vertices": [[x, y, z], ...]}``."""
    from vfcert.io import read_bounded, strict_json_loads
    data = read_bounded(path, "region file")  # its own one-line refusal, not wrapped
    try:
        obj = strict_json_loads(data)
    except ValueError as exc:
        raise InvalidInputError(f"{path}: not a region file ({exc})") from None
    if not isinstance(obj, dict) or set(obj) != {"vertices"}:
        raise InvalidInputError(f'{path}: a region file is {{"vertices": [[x, y, z], ...]}}')
    from vfcert.readers import real_array
    return polytope_region(real_array(obj["vertices"], "vertices", path, InvalidInputError))  # a bool is no number


def region_from_record(record) -> Region:
    """The region a gain file records (``{"box": [...]}`` or ``{"vertices": [...]}``)."""
    if not isinstance(record, dict) or len(record) != 1:
        raise InvalidInputError('a region record is {"box": [6 numbers]} or {"vertices": [[x, y, z], ...]}')
    if "box" in record:
        return box_region(record["box"])
    if "vertices" in record:
        return polytope_region(record["vertices"])
    raise InvalidInputError('a region record is {"box": [6 numbers]} or {"vertices": [[x, y, z], ...]}')


@dataclass(frozen=True, eq=False)
class RegionCertificate:
    """Theorem 2's γ and F_min over a region, with the vertices where they are attained."""

    region: Region
    gamma_theorem2: float
    vertex: np.ndarray
    margin: float
    exact: float
    min_frame_rate: dict

    def to_dict(self) -> dict:
        return {"region": self.region.record(), "gamma_theorem2_region": self.gamma_theorem2,
                "gamma_theorem2_region_vertex": self.vertex.tolist(), "margin_theorem2_region": self.margin,
                "gamma_theorem2_region_exact": self.exact,
                "min_frame_rate_region": {str(d): v["F_min"] for d, v in self.min_frame_rate.items()},
                "min_frame_rate_region_vertex": {str(d): v["vertex"] for d, v in self.min_frame_rate.items()}}


def certify_region(K_c, K_e, region: Region, delays=(0, 1)) -> RegionCertificate:
    """Theorem 2's γ over a region (exact: its largest vertex γ) and F_min at its worst vertex.

    The printed γ is verified by eigenvalues: ``P(γ) >= 0`` at every vertex.

    Raises
    ------
    NotCertifiableError
        When Theorem 2's storage certifies no finite γ at some vertex (naming it).
    """
    from vfcert.validate import as_gain
    from vfcert.certify.sampled.hybrid import min_frame_rate
    Kc, Ke = as_gain(K_c, "K_c"), as_gain(K_e, "K_e")
    _, Ke_cert = classify_invariance(Ke)
    worst, where = -1.0, None
    for v in region.vertices:
        try:
            g = gamma_theorem2(Kc, Ke_cert, v)
        except NotCertifiableError as exc:
            raise NotCertifiableError(f"no finite gamma with the paper's storage over the region: at the vertex "
                                      f"{v.tolist()}, {str(exc).removeprefix('no finite gamma: ')}") from None
        if g > worst:
            worst, where = g, v
    gamma, margin = round_up_verified(worst, lambda x: _worst_vertex_P(Kc, Ke_cert, region, x))
    fmin = {}
    for d in delays:
        values = [min_frame_rate(K(Kc, Ke, v), d) for v in region.vertices]
        k = int(np.argmax(values))
        fmin[int(d)] = {"F_min": float(values[k]), "vertex": region.vertices[k].tolist()}
    return RegionCertificate(region, gamma, np.array(where), margin, worst, fmin)


def _worst_vertex_P(Kc, Ke_cert, region, gamma):
    """The P(γ) whose smallest eigenvalue is the least over the vertices (for the rounding)."""
    Ps = [P(Kc, Ke_cert, v, gamma) for v in region.vertices]
    return min(Ps, key=lambda M: lambda_min(M))


def linear_floor_sampled(K_c, K_e, region: Region, n: int = 5) -> dict:
    """The linear floor's largest value on a grid of the region: a sample, not a bound over it."""
    from vfcert.validate import as_gain
    Kc, Ke = as_gain(K_c, "K_c"), as_gain(K_e, "K_e")
    pts = region.grid(n)
    values = [gamma_linear(K(Kc, Ke, p)) for p in pts]
    k = int(np.argmax(values))
    return {"gamma_linear_region_sampled": float(values[k]), "gamma_linear_region_sampled_at": pts[k].tolist(),
            "gamma_linear_region_points": int(len(pts)),
            "gamma_linear_region_label": "the largest value on a grid of the region: sampled, not a bound"}


def dumps_region(region: Region) -> str:
    return json.dumps(region.record())
