"""The region of attraction of the real loop and its local L2 gain: what is proven, what is sampled.

Theorem 2's gamma is the L2 gain of the loop *without* the error n of the linearisation (32).
Of the real loop (exact calibration, no noise) it says nothing by itself. This module
certifies a level set ``S_c = {V <= c}`` of Theorem 2's storage (42) on which

- ``|n| <= rho |e_e|`` holds with a proven rho (:func:`vfcert.certify.realloop.proof.n_ratio_bound`),
- every true and estimated feature point is in front of the camera, deeper than ``z_min`` and
  inside the image, and J keeps full rank (closed forms over balls),

and ``rho`` passes the decay condition (:func:`vfcert.certify.realloop.lmi.rho_max`): then V decreases
along every solution in S_c, S_c is invariant and every solution that starts in it converges
to the reference. On the same set the local-gain condition gives
``int |e|^2 <= gamma^2 int |w|^2 + 2 V(0)`` for as long as the state stays in S_c, which it
does while ``V(0) + gamma^2 int |w|^2 / 2 <= c``.

The sampled level (the same conditions with the supremum of ``|n|/|e_e|`` and the features
checked on seeded samples of S_c) is printed beside it, labelled: a sampled supremum is a lower
bound of the true one, so the sampled level is not proven.

References
----------
.. [1] The paper, eqs. (32), (42), (47), (48) and its conclusion (the region of attraction is
   left as future work); docs/theory.rst *The real loop*.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
import json
import math
import os
from typing import Any

import numpy as np

from vfcert.certify.checks import classify_invariance
from vfcert.certify.certificate import certify_gains
from vfcert.certify.model import E0, K
from vfcert.certify.noise import E_n
from vfcert.errors import InvalidInputError, NotCertifiableError, VfcertError
from vfcert.io import atomic_write, first_difference, json_safe
from vfcert.lie import exp, log
from vfcert.memo import Memo, key
from vfcert.validate import as_gain, as_pose_position, as_positive
from vfcert.camera import check_camera, feature_points_camera, grid_features, project
from vfcert.sim.loop import _outside_image
from vfcert.certify.realloop.proof import _jacobian_derivatives, binding_above, n_ratio_bound, visibility_level
from vfcert.sim.roa.sampled import sample_level_set, sampled_n_ratio, storage
from vfcert.certify.realloop.lmi import decay_matrix, local_gamma, rho_max
from vfcert.certify.design.realloop.record import DEFAULT_IMAGE_SIZE, DEFAULT_MIN_DEPTH, level_radii  # one default

__all__ = ["RegionOfAttraction", "region_of_attraction", "paper_start_error", "DEFAULT_IMAGE_SIZE",
           "DEFAULT_MIN_DEPTH", "level_radii"]

_CURVE_POINTS = 12


def paper_start_error(p_d=(0.0, 0.0, 1.0), R_d=None):
    """The error ``(p_ec, w_ec, p_ee, w_ee)`` at t = 0 of the paper's scenario (estimate at the reference)."""
    from vfcert.sim.scenarios import PaperScenario
    p, R, _ = PaperScenario().state(0.0)
    R_d = np.eye(3) if R_d is None else np.asarray(R_d, float)
    p_bar, R_bar = np.array([0.0, 0.0, 1.0]), np.eye(3)  # the simulator's default estimate
    return (p_bar - np.asarray(p_d, float), log(R_bar @ R_d.T), p[0] - p_bar, log(R_bar.T @ R[0]))


def _error_storage(err):
    p_ec, w_ec, p_ee, w_ee = (np.asarray(x, float)[None] for x in err)
    return float(storage(p_ec, exp(w_ec), p_ee, exp(w_ee))[0])


_TIMINGS = ("seconds", "solve_time", "wall_time")
"""Keys of a result that time its computation: the machine's, not the gains', so left out of the comparison."""


def _without_timings(value):
    if isinstance(value, dict):
        return {k: _without_timings(v) for k, v in value.items() if k not in _TIMINGS}
    if isinstance(value, list):
        return [_without_timings(v) for v in value]
    return value


def _rederived(d, path):
    """The result of :func:`region_of_attraction` (and of the boundary runs) for the gains, camera and seeds a
    saved file names, provided every number the file holds is that one's; else a one-line refusal.

    Nothing a file says is shown as proven or as simulated unless the gains give it again: the proof, the
    sampled level (same samples and seed) and the runs from the boundary (same N and seed) are re-done.
    """
    import inspect

    from vfcert.readers import real_array
    cam, sampled = d.get("camera"), d.get("sampled")
    if not isinstance(cam, dict) or not {"focal_length", "image_size", "min_depth", "features"} <= set(cam):
        raise InvalidInputError(f"{path}: camera must hold focal_length, image_size, min_depth and features")
    if not isinstance(sampled, dict) or "seed" not in sampled:
        raise InvalidInputError(f"{path}: sampled must hold the seed of the samples")
    try:
        K_c = real_array(d["K_c"], "K_c", path, InvalidInputError)
        K_e = real_array(d["K_e"], "K_e", path, InvalidInputError)
        p_d = real_array(d["p_d"], "p_d", path, InvalidInputError)
        features = real_array(cam["features"], "camera.features", path, InvalidInputError)
        size = None if cam["image_size"] is None else real_array(cam["image_size"], "camera.image_size", path,
                                                                 InvalidInputError)
        init, frame, focal = d["init"], d["frame"], d["focal"]
        # the arguments the file was computed with, wherever the result records them (the camera loop's frame
        # rate, delay and starts in its camera and sampled records; the samples in the continuous one's)
        cont = d.get("continuous") if isinstance(d.get("continuous"), dict) else {}
        samples = sampled.get("samples", (cont.get("sampled") or {}).get("samples", 4000))
        frame_rate = cam.get("frame_rate", None if frame is None else frame["frame_rate"])
        delay = cam.get("delay", 0 if frame is None else frame["delay"])
        extra = {}
        if "starts" in sampled and "camera_starts" in inspect.signature(region_of_attraction).parameters:
            extra["camera_starts"] = sampled["starts"]
        R_d = real_array(d["R_d"], "R_d", path, InvalidInputError)
        fresh = region_of_attraction(
            K_c, K_e, p_d, R_d, cam["focal_length"], None if size is None else tuple(size), cam["min_depth"],
            features, samples, sampled["seed"],
            None if init is None else tuple(real_array(init["error"], "init.error", path, InvalidInputError)),
            frame_rate, delay or 0, None if focal is None else focal["focal_error"], **extra)
        if d["simulation"] is not None:
            from vfcert.sim.roa.boundary import simulate_boundary
            fresh = replace(fresh, simulation=simulate_boundary(fresh, d["simulation"]["runs"], sampled["seed"],
                                                                progress=False))
        if d.get("curve") is not None:  # the proven local gamma against the radius (roa --curve), computed again
            from vfcert.sim.roa.curve import gamma_curve
            fresh = replace(fresh, curve=gamma_curve(K_c, K_e, p_d, R_d, fresh.camera, d["curve"]["structure"]))
    except VfcertError as exc:
        raise InvalidInputError(f"{path}: does not re-derive from its gains ({' '.join(str(exc).split())})") from None
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise InvalidInputError(f"{path}: malformed ({type(exc).__name__}: {exc}): not a file vfcert roa --out "
                                "wrote") from None
    hit = first_difference(_without_timings(json.loads(json.dumps(json_safe(d)))),
                            _without_timings(json.loads(json.dumps(fresh.to_dict()))))
    if hit:
        raise InvalidInputError(f"{path}: {hit} is not what its gains and camera give: the file was edited; "
                                "re-create it with vfcert roa")
    return fresh


@dataclass(frozen=True)
class RegionOfAttraction:
    """A certified region of attraction of the real loop, its local gain, and what was only sampled.

    Attributes
    ----------
    K_c, K_e : list
        The gains (6 x 6).
    p_d : list
        Reference position [m].
    camera : dict
        ``focal_length`` [px], ``image_size`` [px] or None, ``min_depth`` [m], ``n_features``, ``features``.
    rho_star : float
        The largest sector bound ``|n| <= rho |e_e|`` under which V decreases.
    rho_star_tau : float or None
        Its S-procedure multiplier (the eigenvalues are checked at it).
    rho_finite_gain : float
        The largest rho with a finite local L2 gain.
    level_proven : float
        The proven level c of Theorem 2's storage (0: no region certified; see ``reason``).
    binding : str
        What stops the proven level from growing: ``"n"``, ``"image"``, ``"depth"`` or ``"rank"``.
    proof : dict
        The bound of ``|n|/|e_e|`` at the proven level and its constants, the multiplier and the
        least eigenvalue of the decay condition at that bound, the visibility level, and the
        sampled supremum at the same level with the point where it was found.
    level_sampled : float
        The level with sampled suprema in place of the proofs (not proven).
    binding_sampled : str
        What stops the sampled level.
    sampled : dict
        ``samples`` a level and ``seed``.
    radius_translation_mm, radius_rotation_deg : float
        The largest pure translation and rotation error of one pose inside the proven level.
    radius_translation_mm_sampled, radius_rotation_deg_sampled : float
        The same for the sampled level.
    local_gamma : float or None
        The local L2 gain at the proven level; None with ``local_gamma_reason``.
    local_gamma_tau : float or None
        Its multiplier.
    local_gamma_reason : str or None
        Why no local gain is finite at the proven level.
    local_gamma_level : float or None
        The level ``local_gamma_at_level`` and the disturbance energy are for: the proven level,
        or the largest level of the curve below it with a finite gain.
    local_gamma_at_level : float or None
        The local gain there.
    local_gamma_curve : list of dict
        ``{"level": c, "gamma": gamma or None}`` up to the proven level.
    disturbance_energy : float or None
        ``int |w|^2`` that keeps a run from ``V(0) = 0`` inside ``S_c`` at ``local_gamma_level``.
    gamma_theorem2 : float or None
        Theorem 2's gamma of the same gains: the gain without n.
    paper_scenario_V0 : float
        V at the start of the paper's scenario.
    paper_scenario_inside : bool
        Whether that start lies inside the proven level.
    reason : str or None
        Why no region is certified.
    init : dict or None
        A given initial error, its V and whether it lies inside.
    frame : dict or None
        The camera's one-frame condition (linearised, not a proof).
    focal : dict or None
        The practical-stability estimate under a focal error (not a proof).
    simulation : dict or None
        Runs from the boundary (:func:`vfcert.sim.roa.boundary.simulate_boundary`).
    curve : dict or None
        The proven local gamma against the radius, of these gains and of the real-loop design at each
        radius (:func:`vfcert.sim.roa.curve.gamma_curve`).
    continuous : dict or None
        With a camera: the continuous-time result of the same gains and camera, for comparison.
    storage_camera : dict or None
        With a camera: the lifted storage and its multipliers (every number of the eigenvalue check of
        :func:`vfcert.certify.realloop.camera.storage.condition_matrix`).
    R_d : list or None
        The reference rotation (3 x 3) the region was proven at; None in a file written before it was
        recorded, which is read as the identity.
    kind : str
        ``"vfcert-roa"``, the file's kind.
    """

    K_c: list
    K_e: list
    p_d: list
    camera: dict
    rho_star: float
    rho_star_tau: float | None
    rho_finite_gain: float
    level_proven: float
    binding: str
    proof: dict
    level_sampled: float
    binding_sampled: str
    sampled: dict
    radius_translation_mm: float
    radius_rotation_deg: float
    radius_translation_mm_sampled: float
    radius_rotation_deg_sampled: float
    local_gamma: float | None
    local_gamma_tau: float | None
    local_gamma_reason: str | None
    local_gamma_level: float | None
    local_gamma_at_level: float | None
    local_gamma_curve: list
    disturbance_energy: float | None
    gamma_theorem2: float | None
    paper_scenario_V0: float
    paper_scenario_inside: bool
    reason: str | None = None
    init: dict | None = None
    frame: dict | None = None
    focal: dict | None = None
    simulation: dict | None = None
    curve: dict | None = None
    continuous: dict | None = None
    storage_camera: dict | None = None
    R_d: list | None = None  # the reference rotation; a file written before it was recorded is read as I
    kind: str = field(default="vfcert-roa")

    def to_dict(self) -> dict:
        """Plain JSON-ready dictionary (the CLI's ``--json``)."""
        return json_safe(asdict(self))

    def save(self, path: str | os.PathLike) -> str:
        """Write the result as JSON (atomically); :meth:`load` reads it back.

        Parameters
        ----------
        path : str or os.PathLike
        """
        atomic_write(path, json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n")
        return str(path)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "RegionOfAttraction":
        """Read a result written by :meth:`save`.

        Parameters
        ----------
        path : str or os.PathLike
        """
        from vfcert.io import read_bounded, strict_json_loads
        data = read_bounded(path, "region-of-attraction file")  # its own one-line refusal, not wrapped
        try:
            d = strict_json_loads(data)  # bounded depth and size, no duplicate keys, no NaN
        except ValueError as exc:
            raise InvalidInputError(f"{path}: not a region-of-attraction JSON file ({exc})") from None
        if not isinstance(d, dict) or d.get("kind") != "vfcert-roa":
            raise InvalidInputError(f"{path}: not a region-of-attraction file (kind must be 'vfcert-roa')")
        names = set(cls.__dataclass_fields__)
        if "R_d" not in d:  # written before R_d was recorded: such a result was computed at R_d = I
            d = {**d, "R_d": np.eye(3).tolist()}
        if set(d) != names:  # closed: every key the writer writes, no other
            odd = sorted(set(d) ^ names)
            raise InvalidInputError(f"{path}: {'unexpected' if set(d) - names else 'missing'} keys {odd[:5]}: not "
                                    "a file vfcert roa --out wrote")
        _rederived(d, str(path))  # every number of it computed again from its gains, or refused
        return cls(**d)  # what the file holds (equal to the result computed again, its timings aside)

    def table(self) -> list[tuple[str, str]]:
        """Rows for a terminal table: each number with what it is."""
        rows = [("rho* (V decreases when |n| <= rho |e_e|)", f"{self.rho_star:.4g} (verified multiplier)"),
                ("largest rho with a finite local gain", f"{self.rho_finite_gain:.4g}")]
        if self.reason:
            rows.append(("proven level", self.reason if self.reason.startswith("no region")
                         else f"no region certified: {self.reason}"))
        else:
            b = self.proof
            rows += [("proven level c (V <= c)", f"{self.level_proven:.4g}: {self.radius_translation_mm:.3g} mm or "
                      f"{self.radius_rotation_deg:.3g} deg; binds: {self.binding}"),
                     ("  |n|/|e_e| on it", f"proven <= {b['n_bound']['ratio']:.4g}{_route(b['n_bound'])}, sampled "
                      f"{b.get('sampled_ratio_at_level', float('nan')):.3g}"),
                     ("  J keeps its rank", f"|J0^+ (J - J0)| <= {b['n_bound']['e_bound']:.3g} < 1 (|J0^+| "
                      f"{b['n_bound']['pinv_norm']:.3g})"),
                     ("  features in view, deep enough", f"up to level {b['visibility_level']:.4g} (proven; binds: "
                      f"{b['visibility_binding']})")]
        if self.storage_camera is not None or self.continuous is not None:
            rows[len(rows):] = _camera_rows(self)
        else:
            rows.append(("sampled level (sampled, not proven)",
                         f"{self.level_sampled:.4g}: {self.radius_translation_mm_sampled:.3g} mm or "
                         f"{self.radius_rotation_deg_sampled:.3g} deg; binds: {self.binding_sampled}"))
            rows.append(("  samples", f"{self.sampled['samples']} a level, seed {self.sampled['seed']}"))
        t2 = "none" if self.gamma_theorem2 is None else f"{self.gamma_theorem2:.4g}"
        rows.append(("Theorem 2's gamma (the loop without n)", t2))
        if self.local_gamma is not None:
            rows.append(("local gamma of the real loop", f"{self.local_gamma:.4g} on the proven level"))
        else:
            rows.append(("local gamma of the real loop", f"none on the proven level: {self.local_gamma_reason}"))
            if self.local_gamma_at_level is not None:
                rows.append(("  at a lower level", f"{self.local_gamma_at_level:.4g} at c = {self.local_gamma_level:.4g} "
                             "(the largest level of the curve with a finite gain)"))
        if self.disturbance_energy is not None:
            rows.append(("disturbance energy from rest", f"int |w|^2 <= {self.disturbance_energy:.4g} keeps V <= "
                         f"{self.local_gamma_level:.3g}"))
        rows.append(("paper scenario's start", f"V(0) = {self.paper_scenario_V0:.4g}: "
                     + ("inside" if self.paper_scenario_inside else "outside") + " the proven level"))
        if self.init:
            rows.append(("given initial error", f"V(0) = {self.init['V0']:.4g}: "
                         + ("inside" if self.init["inside"] else "outside") + " the proven level"))
        if self.frame:
            rows.append((f"camera at {self.frame['frame_rate']:g} Hz: rho*_h", self.frame["text"]))
        if self.focal:
            rows.append(("with a focal error", self.focal["text"]))
        if self.simulation:
            s = self.simulation
            rows.append(("simulated from the proven level's boundary",
                         f"{s['converged']} of {s['runs']} converged; largest V {s['max_V']:.4g} (level "
                         f"{s['level']:.3g}); V decreased in {s['decreasing']} of {s['runs']}"))
            if s.get("factors"):
                rows.append(("  true basin / proven (distance, per direction)",
                             ", ".join(f"{f:.3g}" + ("+" if not ok else "") for f, ok in
                                       zip(s["factors"], s["factor_bounded"]))))
        if self.curve:
            rows.append(("proven local gamma against the radius", "these gains | the real-loop design at each radius "
                         f"({self.curve['structure']}, gains <= {self.curve['limits']['kc_max']:g}, rate <= "
                         f"{self.curve['limits']['rate_max']:.4g} 1/s as these gains)"))
            for p in self.curve["points"]:
                rows.append((f"  {p['radius_mm']:.3g} mm or {p['radius_deg']:.3g} deg (c = {p['level']:.3g})",
                             f"{_g(p['gamma_gains'])} | {_g(p['gamma_design'])} (rho(c) {p['rho']:.3g})"))
        return rows

    def plot(self, ax: Any = None) -> Any:
        """A slice of the proven and sampled levels with simulated trajectories (see :mod:`vfcert.sim.roa.plot`).

        Parameters
        ----------
        ax : matplotlib Axes | None
            Where to draw (default the current axes).
        """
        from vfcert.sim.roa.plot import plot_region
        return plot_region(self, ax)


def _g(gamma):
    return "none" if gamma is None else f"{gamma:.4g}"


def _camera_rows(res):
    """The table's rows of a camera result: the proof's levels and the sampled camera basin (:mod:`vfcert.sim.roa.camera`)."""
    cam, b, st = res.camera, res.proof, res.storage_camera
    rows = [("camera", (f"{cam['frame_rate']:g} Hz, {cam['delay']} frame(s) of latency, inputs held; "
                        f"F_min = {b['f_min']:.4g} Hz"))]
    if st is not None:
        rows += [("  every frame instant", f"V <= {b['frame_level']:.4g}; between frames V <= {b['between_level']:.4g}"),
                 ("  storage W = V + zeta^T P zeta", (f"W >= (1 - 2 theta) V, theta = {b['theta']:.4g}; LMI least "
                                                      f"eigenvalue {st['lambda_min_L']:.3g} (checked at the stored "
                                                      "numbers)"))]
    if res.continuous is not None:
        rows.append(("continuous-time proven level", (f"{res.continuous['level_proven']:.4g} (binds: "
                                                      f"{res.continuous['binding']})")))
    s = res.sampled
    if not s.get("starts"):
        return rows + [("camera basin (sampled, not proven)", "not run: " + s["label"].split(": ", 1)[-1])]
    rows.append(("camera basin (sampled, not proven)",
                 f"{res.level_sampled:.4g}: {res.radius_translation_mm_sampled:.3g} mm or "
                 f"{res.radius_rotation_deg_sampled:.3g} deg; {s.get('starts', 0)} starts from rest a level, seed "
                 f"{s.get('seed')}; first failure: "
                 + (f"{s['first_failure']:.4g} ({s['failure']})" if s.get("first_failure") else "none found")))
    return rows


def _route(n_bound):
    """Which proven bound of |n|/|e_e| gave the ratio, and what the other one says (a saved result may predate them)."""
    norm, structured = n_bound.get("norm_ratio"), n_bound.get("structured_ratio")
    if norm is None or structured is None:
        return ""
    return (f" (structured bound; the norm bound: {norm:.3g})" if structured <= norm
            else f" (norm bound; the structured bound: {structured:.3g})")


def _check_camera(focal_length, image_size, min_depth):
    lam, image_size = check_camera(focal_length, image_size)
    z_min = as_positive(min_depth, "least depth [m]")
    return lam, image_size, z_min


def _check_features(features):
    po = grid_features() if features is None else np.asarray(features, dtype=float)
    if po.ndim != 2 or po.shape[1] != 3 or po.shape[0] < 4 or not np.all(np.isfinite(po)):
        raise InvalidInputError(f"features must be a finite (n, 3) array of the target's points with n >= 4, "
                                f"got shape {po.shape}")
    return po


def _proven_level(rho_ok, c_vis, p_d, R_d, po, derivs):
    """Bisection on log c: the largest c <= c_vis whose proven bound of |n|/|e_e| is <= rho_ok."""
    cap = min(c_vis, 0.999)

    def ok(c):
        b = n_ratio_bound(c, p_d, R_d, po, derivs)
        return math.isfinite(b.ratio) and b.ratio <= rho_ok, b
    good, bnd = ok(cap)
    if good:
        return cap, bnd
    lo, hi = math.log(1e-14), math.log(cap)
    good, bnd_lo = ok(1e-14)
    if not good:
        return 0.0, bnd_lo
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        g, b = ok(math.exp(mid))
        if g:
            lo, bnd_lo = mid, b
        else:
            hi = mid
    return math.exp(lo), bnd_lo


_VISIBLE = Memo(256)


def _sampled_visible(c, p_d, R_d, po, lam, image_size, z_min, samples, seed):
    """Whether the sampled points of ``S_c`` keep every feature in view and deep enough (memoised: no gains in it)."""
    k = key(float(c), np.asarray(p_d, float), np.asarray(R_d, float), np.asarray(po, float), float(lam),
            None if image_size is None else tuple(float(v) for v in image_size), float(z_min), int(samples), int(seed))
    return _VISIBLE.get(k, lambda: _sampled_visible_uncached(c, p_d, R_d, po, lam, image_size, z_min, samples, seed))


def _sampled_visible_uncached(c, p_d, R_d, po, lam, image_size, z_min, samples, seed):
    rng = np.random.default_rng(seed + 1)
    p_ec, w_ec, p_ee, w_ee = sample_level_set(c, samples, rng)
    # plus the pure translations along each face of the image pyramid and the optical axis:
    # p_ec = p_ee = sqrt(c) n on V = c, which move every point by 2 sqrt(c) n (the near-worst case)
    t_x, t_y = (image_size[0] / (2 * lam), image_size[1] / (2 * lam)) if image_size else (1.0, 1.0)
    normals = np.array([[1, 0, -t_x], [-1, 0, -t_x], [0, 1, -t_y], [0, -1, -t_y], [0, 0, -1.0]])
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    zero = np.zeros_like(normals)
    p_ec, p_ee = np.vstack([p_ec, math.sqrt(c) * normals]), np.vstack([p_ee, math.sqrt(c) * normals])
    w_ec, w_ee = np.vstack([w_ec, zero]), np.vstack([w_ee, zero])
    Rb = exp(w_ec) @ R_d
    pb = p_d + p_ec
    worst = None
    for p, R in ((pb, Rb), (pb + p_ee, Rb @ exp(w_ee))):
        q = feature_points_camera(p, R, po)
        if np.any(q[..., 2] < z_min):
            return False, "depth"
        if np.any(_outside_image(project(q, lam), image_size)):
            worst = "image"
    return worst is None, worst


def _sampled_level(rho_ok, p_d, R_d, po, lam, image_size, z_min, samples, seed):
    def ok(c):
        vis, why = _sampled_visible(c, p_d, R_d, po, lam, image_size, z_min, samples, seed)
        if not vis:
            return False, why
        r, _ = sampled_n_ratio(c, p_d, R_d, po, samples, seed)
        return r <= rho_ok, "n"
    lo, hi, why = math.log(1e-8), math.log(0.999), "n"
    good, _ = ok(0.999)
    if good:
        return 0.999, "none below 1"
    for _ in range(24):
        mid = 0.5 * (lo + hi)
        g, w = ok(math.exp(mid))
        if g:
            lo = mid
        else:
            hi, why = mid, w
    return math.exp(lo), why


def region_of_attraction(K_c, K_e, p_d=(0.0, 0.0, 1.0), R_d=None, focal_length=800.0,
                         image_size=DEFAULT_IMAGE_SIZE, min_depth=DEFAULT_MIN_DEPTH, features=None,
                         samples=4000, seed=0, init=None, frame_rate=None, delay=0,
                         focal_error=None, camera_starts=None, progress=None) -> RegionOfAttraction:
    """Certify a region of attraction and the local L2 gain of the real loop (exact calibration).

    Parameters
    ----------
    K_c, K_e : float, six numbers or array_like (6, 6)
        Gains of (46); ``K_e = diag(K_ep, k I3)`` (the conditions are exact for every rotation estimate).
    p_d : array_like, shape (3,)
        Reference position [m].
    R_d : array_like (3, 3), optional
        Reference rotation (default the identity).
    focal_length : float
        lambda [px].
    image_size : (width, height) or None
        The image [px], centred on the principal point; None: unbounded.
    min_depth : float
        Least depth of a feature point [m].
    features : array_like (n, 3), optional
        The target's points in its frame (default the 3 x 3 grid of pitch 0.1 m).
    samples, seed : int
        Samples a level for the sampled level, and their seed.
    init : tuple of four array_like (3,), optional
        An initial error ``(p_ec, w_ec, p_ee, w_ee)`` to place against the proven level.
    frame_rate : float, optional
        Prove the region of the loop a camera of this frame rate runs (inputs held over a frame,
        :mod:`vfcert.sim.roa.camera`): the result's levels are then the camera loop's, and
        ``continuous`` holds this function's result without a camera.
    delay : int
        Latency in frames (with ``frame_rate``): frame k's inputs use the image of frame k - delay.
    focal_error : float, optional
        Also print the first-order practical-stability radius under this relative focal error.
    camera_starts : int, optional
        With a camera: starts from rest a level for the sampled camera basin (default
        :data:`vfcert.sim.roa.camera_basin.STARTS`; 0: none).
    progress : callable, optional
        With a camera: called with a line of text per level the proof tries.

    Returns
    -------
    RegionOfAttraction

    References
    ----------
    .. [1] The paper, eqs. (32), (42), (47), (48); docs/theory.rst *The real loop*.
    """
    if frame_rate is not None:  # the camera loop: proven on its own, beside the continuous result
        from vfcert.sim.roa.camera import camera_region
        F = as_positive(frame_rate, "frame rate [Hz]")
        if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) or not 0 <= delay <= 10:
            raise InvalidInputError(f"delay must be a whole number of frames from 0 to 10, got {delay!r}")
        cont = region_of_attraction(K_c, K_e, p_d, R_d, focal_length, image_size, min_depth, features, samples,
                                    seed, init, None, 0, focal_error)
        res = camera_region(cont, F, int(delay), R_d, camera_starts, progress)
        (rt, rr), (rts, rrs) = level_radii(res.level_proven), level_radii(res.level_sampled)
        return replace(res, radius_translation_mm=rt, radius_rotation_deg=rr, radius_translation_mm_sampled=rts,
                       radius_rotation_deg_sampled=rrs)
    Kc, Ke = as_gain(K_c, "K_c"), as_gain(K_e, "K_e")
    p_d = as_pose_position(p_d)
    from vfcert.validate import as_rotation
    R_d = np.eye(3) if R_d is None else as_rotation(R_d, "R_d")  # a matrix that is no rotation is refused
    lam, image_size, z_min = _check_camera(focal_length, image_size, min_depth)
    po = _check_features(features)
    check_camera(lam, image_size, po, p_d, R_d)  # a target of a few pixels is a unit mistake
    if not (isinstance(samples, (int, np.integer)) and 100 <= samples <= 10 ** 7):
        raise InvalidInputError(f"samples must be a whole number from 100 to 1e7, got {samples!r}")
    if classify_invariance(Ke)[0] != "exact":
        raise NotCertifiableError("the region of attraction is certified for K_e = diag(K_ep, k I3) only (the "
                                  "conditions are exact for every rotation estimate); this K_e has an anisotropic "
                                  "rotation block")
    K_mat, En = K(Kc, Ke, p_d, R_d), E_n(Ke)
    rho_star, tau_star = rho_max(K_mat, En)
    rho_fg, _ = rho_max(K_mat - 0.5 * np.eye(12), En)
    c_vis, vis_binding = visibility_level(p_d, R_d, po, z_min, lam, image_size)
    if c_vis <= 0:
        raise InvalidInputError(f"the target does not fit in the image at p_d = {p_d.tolist()} (a feature point is "
                                f"outside the {image_size} px image or nearer than {z_min:g} m at the reference "
                                "itself): move p_d, or give a larger --image-size or a smaller --focal-length")
    derivs = _jacobian_derivatives(p_d, R_d, po)
    reason = None
    if rho_star <= 0:
        reason = "rho* = 0: K is not positive definite, so no sector bound on n gives decay"
        c_proven, bnd, binding = 0.0, n_ratio_bound(1e-14, p_d, R_d, po, derivs), "n"
    else:
        c_n, bnd = _proven_level(rho_star, c_vis, p_d, R_d, po, derivs)
        if c_n >= c_vis * (1 - 1e-12):
            c_proven, binding = c_vis, vis_binding
        else:
            c_proven = c_n
            binding = binding_above(c_n, c_vis, rho_star, p_d, R_d, po, derivs) or "n"
        if c_proven <= 0:
            reason = "the proven bound of |n|/|e_e| exceeds rho* at every level"
    proof = {"n_bound": bnd.to_dict(), "visibility_level": c_vis, "visibility_binding": vis_binding,
             "tau": tau_star, "decay_min_eigenvalue": None}
    if not reason:  # the certificate re-checked at the proven bound itself
        proof["decay_min_eigenvalue"] = float(np.linalg.eigvalsh(decay_matrix(K_mat, En, bnd.ratio, tau_star))[0])
        if not proof["decay_min_eigenvalue"] > 0:
            raise AssertionError("the decay condition failed its eigenvalue check at the proven bound")
    if c_proven > 0:  # the sampled supremum at the same level, beside the proven bound
        r_s, pt = sampled_n_ratio(c_proven, p_d, R_d, po, samples, seed)
        proof["sampled_ratio_at_level"] = r_s
        proof["worst_point"] = [np.asarray(v).tolist() for v in pt]
    c_samp, binding_samp = _sampled_level(rho_star, p_d, R_d, po, lam, image_size, z_min, samples, seed) \
        if rho_star > 0 else (0.0, "n")
    # the local gain: at the proven level, else the largest level below with a finite gain
    E0m = E0()
    g_loc, tau_loc, why, lvl, g_lvl = None, None, None, None, None
    curve = []
    if not reason:
        g_loc, tau_loc = local_gamma(K_mat, E0m, En, bnd.ratio)
        for c in np.geomspace(c_proven * 1e-3, c_proven, _CURVE_POINTS):
            g, _ = local_gamma(K_mat, E0m, En, n_ratio_bound(float(c), p_d, R_d, po, derivs).ratio)
            curve.append({"level": float(c), "gamma": g})
        if g_loc is not None:
            lvl, g_lvl = c_proven, g_loc
        else:
            why = ("K - I/2 is not positive definite: no level has a finite local gain" if rho_fg <= 0 else
                   f"its bound of |n|/|e_e|, {bnd.ratio:.4g}, is not below {rho_fg:.4g}")
            finite = [p for p in curve if p["gamma"] is not None]
            if finite:  # the largest level of the curve with a finite gain
                lvl, g_lvl = finite[-1]["level"], finite[-1]["gamma"]
    energy = 2 * lvl / g_lvl ** 2 if lvl and g_lvl else None
    g2: float | None = None
    try:  # the certificate's value: rounded up until its LMI's eigenvalues pass at it
        g2 = certify_gains(Kc, Ke, p_d, R_d, tight=False).gamma_theorem2
    except VfcertError:  # Theorem 2 need not hold for these gains
        pass
    V0_paper = _error_storage(paper_start_error(p_d, R_d))
    init_rec = None
    if init is not None:
        V0 = _error_storage(init)
        init_rec = {"error": [np.asarray(x, float).tolist() for x in init], "V0": V0, "inside": V0 <= c_proven}
    frame = None  # a camera is proven on its own (above)
    focal = _focal_radius(focal_error, K_mat, En, p_d, R_d, po, lam) if focal_error is not None else None
    rt, rr = level_radii(c_proven)
    rts, rrs = level_radii(c_samp)
    return RegionOfAttraction(
        K_c=Kc.tolist(), K_e=Ke.tolist(), p_d=p_d.tolist(),
        camera={"focal_length": lam, "image_size": list(image_size) if image_size else None, "min_depth": z_min,
                "n_features": int(po.shape[0]), "features": po.tolist()},
        rho_star=rho_star, rho_star_tau=tau_star, rho_finite_gain=rho_fg, level_proven=c_proven, binding=binding,
        proof=proof, level_sampled=c_samp, binding_sampled=binding_samp,
        sampled={"samples": int(samples), "seed": int(seed), "label": "sampled, not proven"},
        radius_translation_mm=rt, radius_rotation_deg=rr, radius_translation_mm_sampled=rts,
        radius_rotation_deg_sampled=rrs, local_gamma=g_loc, local_gamma_tau=tau_loc, local_gamma_reason=why,
        local_gamma_level=lvl, local_gamma_at_level=g_lvl, local_gamma_curve=curve, disturbance_energy=energy,
        gamma_theorem2=g2, paper_scenario_V0=V0_paper, paper_scenario_inside=bool(V0_paper <= c_proven),
        reason=reason, init=init_rec, frame=frame, focal=focal, R_d=R_d.tolist())


def _focal_radius(focal_error, K_mat, En, p_d, R_d, po, lam):
    """First-order practical stability under a focal error: the bias n0 at the reference and ``|e| <= |E_n| |n0| / lambda_min(K)``."""
    eps = float(focal_error)
    if not (math.isfinite(eps) and -0.5 < eps < 0.5):
        raise InvalidInputError("--focal-error is a relative error of the observer's focal length, between -0.5 and 0.5")
    from vfcert.camera import feature_points_camera, measured_estimation_error, project
    q = feature_points_camera(p_d[None], R_d[None], po)
    f = project(q, lam)
    n0, _, _ = measured_estimation_error(f, p_d[None], R_d[None], po, lam * (1 + eps))
    a = float(np.linalg.norm(n0))
    lmin = float(np.linalg.eigvalsh(K_mat)[0])
    radius = float(np.linalg.norm(En, 2)) * a / lmin if lmin > 0 else math.inf
    return {"focal_error": eps, "bias": a, "radius": radius,
            "text": f"bias |n0| = {a:.3g} at the reference; |e| settles within about {radius:.3g} "
                    "(a first-order estimate of practical stability: not a proof)"}

