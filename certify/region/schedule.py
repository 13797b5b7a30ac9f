"""Certified gain schedules: an octree of boxes of reference positions, one gain set per leaf.

The region splits into boxes until each leaf has one gain set certified by Theorem 2 over its
whole box (the vertex LMIs in one SDP, :mod:`vfcert.certify.design.region`) with
``gamma <= G``, or is shown uncertifiable:

* **proven**: at one of its vertices no gains within the limits (and, with a camera, the rate
  bound ``mu c_d F`` there) reach ``gamma <= G`` (the point design's verified optimum is above
  G), so no gain set certifies any box that contains that vertex. Such a box is still split
  down to the depth limit (its other parts may be certifiable), unless every vertex is so;
* **not proven**: the depth limit was reached while every vertex alone is certifiable.

Both kinds are rows of the schedule: nothing is hidden. The octree runs level by level on the
execution layer (:func:`vfcert.dataset.fill`: in process, a local Dask cluster or a
scheduler): each level is a dataset of its own under ``DIR/_work/`` (resumable, as every
dataset), and the schedule itself is the dataset ``DIR`` with one row per leaf.

Axes of zero width are not split, so the leaves tile the region: their union is the box and
two leaves share at most a face.

References
----------
.. [1] The paper, Theorem 2, eqs. (47), (48); the vertex theorem and the switching argument are
   in docs/theory.rst *A region of reference positions* and *Gain schedules*.
"""

from __future__ import annotations

import functools
import math
import os

import numpy as np

from vfcert.dataset import ROW_VERIFIERS, WORK, Dataset, fill
from vfcert.execute import shared_cluster
from vfcert.errors import GainFileError, InvalidInputError, NotCertifiableError, SolverError, VfcertError
from vfcert.certify.design.theorem2 import solve_theorem2
from vfcert.certify.sampled.hybrid import rate_bound
from vfcert.certify.limits import Limits, check_limits
from vfcert.certify.lmi import STRUCTURES
from vfcert.certify.model import K
from vfcert.certify.region.polytope import box_region, certify_region
from vfcert.certify.design.region import region_design
from vfcert.certify.sampled.bracket import Camera
from vfcert.certify.design.verify import tidy_gains, verify_theorem2

__all__ = ["verify_tiling", "MAX_DEPTH", "SCHEDULE_COLUMNS", "schedule_spec", "split_box", "leaf_row", "schedule_chunk",
           "run_schedule", "verify_leaf", "leaf_certificate", "ScheduledGains", "Schedule", "gains_at"]

MAX_DEPTH = 6
"""The deepest octree offered: up to 8^6 = 262,144 boxes at the last level (hours of SDPs)."""
_SECONDS_PER_BOX = 0.3  # a region design and, when it fails, eight point designs (measured, one core)

SCHEDULE_COLUMNS = ("row", "level", "index", "xmin", "xmax", "ymin", "ymax", "zmin", "zmax", "depth", "status",
                    "certified", "K_c", "K_e", "gamma_theorem2_region", "gamma_vertex", "min_frame_rate_region",
                    "rate", "solver_status")


def schedule_spec(box, target_gamma, structure="scalar", limits=None, frame_rate=None, delay=0,
                  stability_margin=0.8, max_depth=4):
    """The spec of a schedule, validated: one line for every bad input, before anything runs.

    Parameters
    ----------
    box : sequence of 6 floats
        ``xmin, xmax, ymin, ymax, zmin, zmax`` [m], z > 0.
    target_gamma : float
        G: every leaf's gain set certifies ``gamma <= G`` over its box.
    structure : str
        One of ``vfcert.certify.lmi.STRUCTURES`` (scalar, diagonal, block, full).
    limits : Limits | None
    frame_rate : float | None
        A camera at F Hz: every leaf's gains meet ``lambda_max(K) <= mu c_d F`` at its vertices.
    delay : int
        Latency in whole frames.
    stability_margin : float
        mu.
    max_depth : int
        The octree's depth limit (at most :data:`MAX_DEPTH`).
    """
    region = box_region(box)  # empty, inverted, non-finite boxes and z <= 0 are refused here
    from vfcert.certify.model import check_target_gamma
    target_gamma = check_target_gamma(target_gamma, "--target-gamma")
    if structure not in STRUCTURES:
        raise InvalidInputError(f"unknown structure {structure!r}; choose one of {', '.join(STRUCTURES)}")
    if isinstance(max_depth, bool) or not isinstance(max_depth, int) or not 0 <= max_depth <= MAX_DEPTH:
        boxes = 8 ** min(int(max_depth), 12) if isinstance(max_depth, int) and max_depth > 0 else 0
        raise InvalidInputError(f"--max-depth must be a whole number from 0 to {MAX_DEPTH}, got {max_depth!r}"
                                + (f" (up to {boxes:,} boxes at its last level, about "
                                   f"{boxes * _SECONDS_PER_BOX / 3600:,.0f} hours of SDPs on one core)"
                                   if boxes else ""))
    if not 0 < stability_margin < 1:
        raise InvalidInputError(f"--stability-margin must be in (0, 1), got {stability_margin!r}")
    camera = None
    if frame_rate is not None:
        Camera(frame_rate, delay)  # validates the camera
        camera = {"frame_rate": float(frame_rate), "delay": int(delay), "stability_margin": float(stability_margin)}
    elif delay:
        raise InvalidInputError("--delay needs --frame-rate")
    return {"box": [float(v) for v in region.box], "target_gamma": float(target_gamma), "structure": structure,
            "limits": (limits or Limits()).to_dict(), "camera": camera, "max_depth": int(max_depth)}


def split_box(box):
    """The children of a box: halves along every axis of positive width (x slowest, z fastest)."""
    halves = []
    for i in range(3):
        lo, hi = box[2 * i], box[2 * i + 1]
        mid = 0.5 * (lo + hi)
        halves.append([(lo, mid), (mid, hi)] if hi > lo else [(lo, hi)])
    return [[*x, *y, *z] for x in halves[0] for y in halves[1] for z in halves[2]]


def _camera(spec):
    c = spec["camera"]
    return None if c is None else Camera(c["frame_rate"], c["delay"])


def _matrix(G):
    return [[float(v) for v in r] for r in np.asarray(G)]


def leaf_row(spec, box, depth):
    """Design and verify one box: a certified leaf, a box to split, or an uncertifiable leaf.

    Returns a dict with the keys of ``SCHEDULE_COLUMNS`` but ``row``, ``level`` and ``index``.
    """
    G, structure = spec["target_gamma"], spec["structure"]
    limits = Limits.from_dict(spec["limits"])
    camera = _camera(spec)
    margin = spec["camera"]["stability_margin"] if spec["camera"] else 0.8
    region = box_region(box)
    row = dict.fromkeys(SCHEDULE_COLUMNS)
    row.update({"xmin": box[0], "xmax": box[1], "ymin": box[2], "ymax": box[3], "zmin": box[4], "zmax": box[5],
                "depth": int(depth), "certified": False})
    try:
        d = region_design(region, structure, limits, "gamma", None, camera, margin)
        rc = d.region
        if rc.gamma_theorem2 <= G:
            d_key = str(spec["camera"]["delay"]) if spec["camera"] else "0"
            row.update({"status": "certified", "certified": True, "K_c": _matrix(d.certificate.K_c),
                        "K_e": _matrix(d.certificate.K_e), "gamma_theorem2_region": rc.gamma_theorem2,
                        "gamma_vertex": rc.vertex.tolist(),
                        "min_frame_rate_region": rc.to_dict()["min_frame_rate_region"].get(d_key),
                        "rate": d.rate, "solver_status": d.solver.get("status")})
            return row
        why = f"the best gains over the box certify gamma = {rc.gamma_theorem2:.6g} > G"
    except (InvalidInputError, NotCertifiableError, SolverError) as exc:  # infeasible limits included
        why = " ".join(str(exc).split())
    bad = []  # vertices that no gains within the limits serve: a box holding one is uncertifiable (proven)
    for v in region.vertices:
        gv = _best_gamma_at(v, structure, limits, camera, margin)
        if gv is None or gv > G * (1 + 1e-6):
            bad.append((v, gv))
            if depth < spec["max_depth"] and len(bad) < len(region.vertices):
                continue  # keep looking: only a box whose every vertex is bad stops before the depth limit
        elif depth < spec["max_depth"]:
            break  # one good vertex: split
    if depth < spec["max_depth"] and len(bad) < len(region.vertices):
        row["status"] = "split"
        return row
    if bad:
        v, gv = bad[0]
        row.update({"status": f"uncertifiable: no gains within the limits reach gamma <= {G:g} at the vertex "
                              f"{[round(float(c), 9) for c in v]} (best gamma there: "
                              f"{'none' if gv is None else f'{gv:.6g}'}; proven for this box"
                              + ("; every vertex is so" if len(bad) == len(region.vertices) else "") + ")",
                    "gamma_vertex": v.tolist()})
        return row
    row["status"] = (f"uncertifiable: depth limit {spec['max_depth']} reached ({why}; not proven: every vertex "
                     "alone is certifiable)")
    return row


def _best_gamma_at(v, structure, limits, camera, margin):
    """The best verified Theorem 2 gamma at one point within the limits and the camera's rate bound; None: none.

    The cached DPP point design (as a sweep's), its gains tidied and checked against every limit at
    that point, then gamma in closed form, rounded up until ``P`` passes its eigenvalue check.
    """
    if camera is not None:
        limits = limits.capped_rate(rate_bound(camera.frame_rate, camera.delay, margin))
    try:
        Kc, Ke, _, _ = solve_theorem2(v, structure, limits)
        Kc, Ke = tidy_gains(Kc, Ke, structure, limits)
        check_limits(Kc, Ke, v, limits)
        return verify_theorem2(Kc, Ke, v)[0]
    except (InvalidInputError, NotCertifiableError, SolverError):
        return None


def schedule_chunk(chunk):
    """One task of a level: every box of ``[start, stop)``."""
    spec = chunk["spec"]
    rows = []
    for i in range(chunk["start"], chunk["stop"]):
        box = spec["boxes"][i]
        try:
            row = leaf_row(spec["schedule"], box, spec["level"])
        except VfcertError as exc:  # recorded with its box; the level goes on
            row = dict.fromkeys(SCHEDULE_COLUMNS)
            row.update({"xmin": box[0], "xmax": box[1], "ymin": box[2], "ymax": box[3], "zmin": box[4],
                        "zmax": box[5], "depth": spec["level"], "certified": False,
                        "status": f"uncertifiable: error: {' '.join(str(exc).split())}"})
        row.update({"row": i, "level": spec["level"], "index": i})
        rows.append(row)
    return rows


def run_schedule(folder, spec, chunk_size=2, workers=None, scheduler=None, progress=True, cluster_timeout=None):
    """Build (or resume) a schedule into a dataset folder, level by level; returns ``(dataset, summary)``.

    ``summary`` has ``levels``, ``boxes`` (designed), ``leaves``, ``certified``, ``uncertifiable``
    and ``complete``; an incomplete level (a cluster gone) leaves ``dataset`` None and
    ``complete`` False: the same call resumes.
    """
    folder = os.fspath(folder)
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise InvalidInputError(f"{folder} exists and is not a folder")
    if os.path.isfile(os.path.join(folder, "_manifest.json")):
        ds = Dataset.open(folder)
        if ds.manifest["kind"] != "schedule" or ds.manifest["spec"] != spec:
            raise InvalidInputError(f"{folder} holds a different {ds.manifest['kind']}; use another --out, or the "
                                    "same arguments to resume")
        if ds.complete:
            return ds, _summary(ds, None)
    boxes, leaves, level, designed = [spec["box"]], [], 0, 0
    warm = functools.partial(_warm, spec)
    with shared_cluster(workers, scheduler, progress, cluster_timeout, warm) as (w, address):  # one cluster, every level
        while boxes:
            level_spec = {"schedule": spec, "level": level, "boxes": boxes}
            ds_level, _ = fill(os.path.join(folder, WORK, f"level-{level}"), "schedule-level", level_spec,
                               len(boxes), chunk_size, schedule_chunk, w, address, progress, cluster_timeout)
            designed += len(boxes)
            if not ds_level.complete:
                return None, {"levels": level + 1, "boxes": designed, "complete": False}
            rows = sorted(ds_level.all_rows(), key=lambda r: r["index"])
            leaves += [r for r in rows if r["status"] != "split"]
            boxes = [child for r in rows if r["status"] == "split"
                     for child in split_box([r[k] for k in ("xmin", "xmax", "ymin", "ymax", "zmin", "zmax")])]
            level += 1
    n = len(leaves)
    ds = Dataset.create_or_resume(folder, "schedule", spec, max(n, 1), n)
    try:
        if not ds.complete:
            ds.write_chunk(0, [{**r, "row": i} for i, r in enumerate(leaves)])
    finally:
        ds.close()
    return ds, _summary(ds, designed)


def _warm(spec):
    """Compile the region and point designs of this spec in a worker (a one-vertex box at the centre)."""
    c = [0.5 * (spec["box"][2 * i] + spec["box"][2 * i + 1]) for i in range(3)]
    try:
        leaf_row({**spec, "max_depth": 0, "target_gamma": 1e-9}, [c[0], c[0], c[1], c[1], c[2], c[2]], 0)
    except VfcertError:
        pass


def _summary(ds, designed):
    rows = list(ds.all_rows())
    bad = [r for r in rows if not r["certified"]]
    return {"levels": 1 + max((r["level"] for r in rows), default=0), "boxes": designed, "leaves": len(rows),
            "certified": len(rows) - len(bad), "uncertifiable": len(bad),
            "uncertifiable_rows": [{"row": r["row"], "box": _box(r), "status": r["status"]} for r in bad],
            "complete": True}


def _box(row):
    return [row[k] for k in ("xmin", "xmax", "ymin", "ymax", "zmin", "zmax")]


def verify_leaf(row, spec, where):
    """Re-verify a certified leaf from its gains: Theorem 2 over its box (every vertex) and the camera.

    Returns the :class:`vfcert.certify.region.polytope.RegionCertificate`.

    Raises
    ------
    GainFileError
        With ``where`` and the reason: not a certified leaf, or a number that does not verify.
    """
    if not row.get("certified") or row.get("K_c") is None:
        raise GainFileError(f"{where}: not a certified leaf ({row.get('status')})")
    Kc = np.array(row["K_c"], dtype=float).reshape(6, 6)
    Ke = np.array(row["K_e"], dtype=float).reshape(6, 6)
    try:
        rc = certify_region(Kc, Ke, box_region(_box(row)))
    except VfcertError as exc:
        raise GainFileError(f"{where}: the gains do not certify over the leaf's box: {exc}") from None
    if not math.isclose(rc.gamma_theorem2, row["gamma_theorem2_region"], rel_tol=1e-9):
        raise GainFileError(f"{where}: stored gamma_theorem2_region = {row['gamma_theorem2_region']!r} disagrees "
                            f"with the recomputed {rc.gamma_theorem2!r}")
    if rc.gamma_theorem2 > spec["target_gamma"]:
        raise GainFileError(f"{where}: gamma = {rc.gamma_theorem2:.10g} over the box exceeds the schedule's target "
                            f"{spec['target_gamma']:g}")
    cam = spec.get("camera")
    if cam:
        bound = rate_bound(cam["frame_rate"], cam["delay"], cam["stability_margin"])
        for v in rc.region.vertices:
            if np.linalg.eigvalsh(K(Kc, Ke, v))[-1] > bound * (1 + 1e-6):
                raise GainFileError(f"{where}: lambda_max(K) at the vertex {v.tolist()} exceeds the camera's rate "
                                    f"bound mu c_d F = {bound:.6g}")
    return rc


def leaf_certificate(row, spec, where):
    """A certified leaf as a gain set: ``(point certificate at the box's centre, region certificate, camera record)``.

    Parameters
    ----------
    row : dict
        A schedule row.
    spec : dict
        The schedule's spec.
    where : str
        Named in errors.
    """
    from vfcert.certify.certificate import certify_gains, with_camera
    rc = verify_leaf(row, spec, where)
    cert = certify_gains(np.array(row["K_c"], dtype=float), np.array(row["K_e"], dtype=float), rc.region.center,
                         tight=False)
    cam, record = spec.get("camera"), None
    if cam:
        camera = Camera(cam["frame_rate"], cam["delay"])
        cert = with_camera(cert, camera)
        record = camera.design_record(cam["stability_margin"])
    return cert, rc, record


class ScheduledGains:
    """The gain set a schedule gives at one reference position.

    Attributes
    ----------
    K_c, K_e : ndarray, shape (6, 6)
    box : list of 6 floats
        The leaf's box.
    gamma : float
        Theorem 2's gamma over the leaf's box (re-verified on lookup).
    row : int
        The leaf's row in the schedule dataset.
    """

    def __init__(self, K_c, K_e, box, gamma, row):
        self.K_c, self.K_e, self.box, self.gamma, self.row = K_c, K_e, box, gamma, row

    def __repr__(self):
        return f"ScheduledGains(row={self.row}, box={self.box}, gamma={self.gamma:.6g})"


def verify_tiling(leaves, box, where):
    """Refuse a schedule whose leaves do not tile its region: every leaf an octree cell of it, no overlap, no hole.

    Parameters
    ----------
    leaves : list of dict
        The rows (``xmin`` ... ``zmax``).
    box : sequence of 6 floats
        The schedule's region.
    where : str
        The dataset, for the message.
    """
    region = np.asarray(box, dtype=float).reshape(3, 2)
    size = region[:, 1] - region[:, 0]
    live = size > 0
    boxes = np.array([_box(r) for r in leaves], dtype=float).reshape(-1, 3, 2)
    if not len(boxes):
        raise InvalidInputError(f"{where}: the schedule has no leaves")
    for r, b in zip(leaves, boxes):
        if np.any(b[~live] != region[~live]) or np.any(b[:, 0] < region[:, 0] - 1e-12 * (1 + abs(region[:, 0])))\
                or np.any(b[:, 1] > region[:, 1] + 1e-12 * (1 + abs(region[:, 1]))) or np.any(b[live, 1] <= b[live, 0]):
            raise InvalidInputError(f"{where}: leaf {r.get('row')} lies outside the schedule's region {list(box)}")
        # an octree cell: its bounds are whole multiples of the region's size over a power of two
        cells = (b[live] - region[live, :1]) / size[live, None] * 2.0 ** int(r.get("depth") or 0)
        if np.any(np.abs(cells - np.round(cells)) > 1e-6):
            raise InvalidInputError(f"{where}: leaf {r.get('row')} is not a cell of the schedule's octree (edited?)")
    vol = np.prod(boxes[:, live, 1] - boxes[:, live, 0], axis=1)
    total = float(np.prod(size[live]))
    if abs(vol.sum() - total) > 1e-9 * total:
        raise InvalidInputError(f"{where}: the leaves cover {vol.sum() / total:.6%} of the region: they do not tile it "
                                "(a hole or an overlap; the dataset was edited): run vfcert schedule again")
    lo, hi = boxes[:, :, 0], boxes[:, :, 1]
    for i in range(len(boxes)):  # interiors pairwise disjoint (equal total volume then means no hole)
        inter = np.prod(np.clip(np.minimum(hi[i, live], hi[i + 1:, live]) - np.maximum(lo[i, live], lo[i + 1:, live]),
                                0, None), axis=1) if i + 1 < len(boxes) else np.zeros(0)
        if np.any(inter > 1e-12 * total):
            j = i + 1 + int(np.argmax(inter))
            raise InvalidInputError(f"{where}: leaves {leaves[i].get('row')} and {leaves[j].get('row')} overlap: they "
                                    "do not tile the region (the dataset was edited)")


class Schedule:
    """A schedule dataset, read: its leaves, and the gains at a reference position.

    Parameters
    ----------
    folder : str or path-like
        A folder written by ``vfcert schedule``.
    """

    def __init__(self, folder):
        self.dataset = Dataset.open(folder)
        if self.dataset.manifest.get("kind") != "schedule":
            raise InvalidInputError(f"{folder} is a {self.dataset.manifest.get('kind')} dataset, not a gain schedule")
        self.spec = self.dataset.manifest["spec"]
        self.leaves = sorted(self.dataset.all_rows(), key=lambda r: r["row"])
        verify_tiling(self.leaves, self.spec["box"], str(folder))

    def leaf_at(self, p_d):
        """The leaf whose box holds ``p_d`` (on a shared face, the first in row order).

        Parameters
        ----------
        p_d : array_like, shape (3,)
        """
        p = np.asarray(p_d, dtype=float).reshape(3)
        for r in self.leaves:
            b = _box(r)
            if all(b[2 * i] - 1e-12 <= p[i] <= b[2 * i + 1] + 1e-12 for i in range(3)):
                return r
        raise InvalidInputError(f"p_d = {p.tolist()} is outside the schedule's region {self.spec['box']}")

    def gains_at(self, p_d) -> ScheduledGains:
        """The certified gains at ``p_d``, re-verified over their leaf's box.

        Parameters
        ----------
        p_d : array_like, shape (3,)

        Raises
        ------
        NotCertifiableError
            When ``p_d`` lies in an uncertifiable leaf (the reason is the leaf's).
        """
        r = self.leaf_at(p_d)
        if not r["certified"]:
            raise NotCertifiableError(f"p_d = {np.asarray(p_d).tolist()} lies in leaf {r['row']}: {r['status']}")
        rc = verify_leaf(r, self.spec, f"{self.dataset.folder} row {r['row']}")
        return ScheduledGains(np.array(r["K_c"], dtype=float), np.array(r["K_e"], dtype=float), _box(r),
                              rc.gamma_theorem2, r["row"])


def gains_at(p_d, folder) -> ScheduledGains:
    """The certified gains a schedule gives at ``p_d`` (:meth:`Schedule.gains_at`).

    Parameters
    ----------
    p_d : array_like, shape (3,)
    folder : str or path-like
        The schedule dataset.
    """
    return Schedule(folder).gains_at(p_d)


def verify_schedule_rows(rows, spec, index, where):
    """A schedule's leaves, re-verified: they tile the region, and every certified leaf over its box."""
    if "box" in spec and "target_gamma" in spec:  # the schedule itself (its levels under _work/ are not leaves)
        verify_tiling(sorted(rows, key=lambda r: r["row"]), spec["box"], where)
        for r in rows:
            if r.get("certified"):
                verify_leaf(r, spec, f"{where} row {r.get('row')}")


ROW_VERIFIERS["schedule"] = verify_schedule_rows
