"""Calibration verdicts over a tolerance box: a witness when unstable, a proof when stable.

A tolerance box bounds the observer's calibration error: its focal length within
``(1 +- eps)`` of the camera's and every coordinate of its feature layout within
``+- delta``. Over the box the analysis gives one of three verdicts, never confused:

- ``"unstable"``: a calibration error of the box (the **witness**) whose biased equilibrium
  is unstable, found by :func:`vfcert.sim.calibration.search.search_box` and evaluated
  exactly; ``vfcert calibration --focal-error ... --layout-error FILE`` reproduces it.
- ``"proven_stable"``: :func:`vfcert.certify.realloop.calibration.prove_box` closed for the box.
- ``"not_found"``: no instability found by search, and no proof: nothing is claimed.

Every equilibrium of a witness is the one the loop reaches: followed from the reference along
the ray of the error (:mod:`vfcert.sim.calibration.continuation`), not Newton's from the
reference pose, which can land on a distant solution.

Beside it, two scales of the box: ``scale_unstable``, the smallest multiple of the box along
the witness's ray at which the continued equilibrium turns unstable or ceases to exist (an upper
bound of the stable tolerance, shown by that point), and ``scale_proven``, the largest multiple
proven stable (a lower bound). The final pose
error over the box does not depend on the gains; it is reported as the largest found.

References
----------
.. [1] The paper, eqs. (32), (46); docs/theory.rst *Calibration errors*.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from vfcert.certify.checks import floor_significant
from vfcert.certify.realloop.calibration import (
    _nominal_stability,
    nominal_jacobian,
    proof_scalings,
    prove_box,
)
from vfcert.certify.sampled.hybrid import delay_constant
from vfcert.sim.calibration.continuation import continue_equilibrium, pose_distance
from vfcert.sim.calibration.equilibrium import (
    DEFAULT_FOCAL_TOLERANCE,
    DEFAULT_LAYOUT_TOLERANCE,
    biased_equilibrium,
    closed_loop_jacobian,
    pixel_noise_rms,
    stability,
)
from vfcert.sim.calibration.search import (
    WITNESS_MARGIN,
    first_order_directions,
    growth_rate,
    search_box,
)

from vfcert.camera import grid_features
from vfcert.errors import InvalidInputError

__all__ = ["VERDICTS", "CalibrationAnalysis", "calibration_analysis", "extent_text", "pose_text"]

VERDICTS = {"unstable": "NOT stable over the box (witness below)",
            "proven_stable": "stable over the box (proven)",
            "not_found": "no instability found by search (not proven)"}


_ROUNDED_TRIES = 5  # rounded-down boxes tried before the unrounded proven one is printed
POSE_ROUNDING = 1e-9  # mm or deg: below this a final pose error is the Newton solve's rounding, printed 0


def _round_down(x, digits=3):
    """x rounded down to ``digits`` significant digits (a proven box stays proven when printed).

    (It used to divide where it should multiply: 0.0171 became 1.7e6, and the box was then found
    by shrinking 1 % at a time from there.)
    """
    return 0.0 if not x > 0 else floor_significant(x, digits)


def pose_text(mm, deg, digits=4):
    """``"X mm, Y deg"`` of a final pose error, a value below the Newton solve's rounding printed as 0.

    The equilibrium is solved to a residual of 1e-13, so a pose error below ``POSE_ROUNDING``
    (mm or deg) is rounding, not an error: a focal error alone used to print ``8.831e-17 deg``.
    """
    def one(v):
        return "0" if abs(v) < POSE_ROUNDING else f"{v:.{digits}g}"
    return f"{one(mm)} mm, {one(deg)} deg"


def extent_text(x):
    """A proven extent in printed units, to the digits it was proven at (never rounded up).

    The proven box is stored as the decimals printed (three significant digits, see
    ``_proven_extent``), so this prints those very decimals; an unrounded extent (a proof
    that closed on no rounded box) is printed rounded down at 12 digits.
    """
    return f"{_round_down(x * (1 + 4e-16), 12):.12g}"


def _proven_extent(x, digits=3):
    """x rounded down to ``digits`` significant digits of its printed unit, and the float proven for it.

    Returns ``(printed, proven)``: ``printed`` the float of the decimal shown, ``proven`` a hair
    above it (1e-12 relative), so that the box proven contains the printed decimal box whichever
    way the float of the decimal is rounded.
    """
    v = _round_down(x, digits)
    return v, v * (1 + 1e-12)


def _witness(rec, focal_error, layout_error, box_focal, box_layout, camera):
    """The JSON record of a witness: the calibration error, its equilibrium and its eigenvalues."""
    eq = rec["equilibrium"]
    scale = max(abs(focal_error) / box_focal if box_focal > 0 else 0.0,
                float(np.abs(layout_error).max()) / box_layout if box_layout > 0 else 0.0)
    out = {"focal_error": float(focal_error), "layout_error": np.asarray(layout_error, float).tolist(),
           "scale": scale, "equilibrium": eq.to_dict(), "residual": eq.residual,
           "translation_error_mm": eq.translation_error_mm, "rotation_error_deg": eq.rotation_error_deg,
           "max_real_eigenvalue": rec["max_real_eigenvalue"], "growth_rate": rec["growth_rate"],
           "unstable_in": [k for k, bad in (("continuous", rec["max_real_eigenvalue"] > WITNESS_MARGIN),
                                            ("camera", camera is not None and rec.get("spectral_radius", 0) > 1
                                             + WITNESS_MARGIN / camera["frame_rate"])) if bad]}
    if "spectral_radius" in rec:
        out["spectral_radius"] = rec["spectral_radius"]
    return out


def _is_witness(rec, camera):
    if rec is None:
        return False
    return rec["max_real_eigenvalue"] > WITNESS_MARGIN or (
        camera is not None and rec["spectral_radius"] > 1 + WITNESS_MARGIN / camera["frame_rate"])


@dataclass(frozen=True)
class CalibrationAnalysis:
    """The verdict of a tolerance box of calibration errors for one gain set, with its witness or proof.

    Attributes
    ----------
    focal_tolerance, layout_tolerance : float
        The box: focal error in ``[-eps, eps]``, every layout coordinate in ``[-delta, delta]`` [m].
    camera : dict | None
        ``frame_rate`` and ``delay`` of the sampled loop checked beside the continuous one.
    verdict : str
        ``"unstable"``, ``"proven_stable"`` or ``"not_found"`` (their texts: ``VERDICTS``).
    witness : dict | None
        The unstable calibration error (with ``focal_error``, ``layout_error`` as n x 3 in
        metres, its equilibrium, residual, pose error, eigenvalue and spectral radius), when unstable;
        ``equilibrium_kind`` is ``"continued"`` (the loop reaches it) or ``"other"`` (with
        ``distance_from_continued_mm``/``_deg``, ``continued_exists`` and ``continued_t_end``).
    proof : dict | None
        The proof's numbers (:func:`vfcert.certify.realloop.calibration.prove_box`), when proven.
    scale_unstable : float | None
        Smallest multiple of the box, along the witness's ray, at which the equilibrium continued
        from the reference turns unstable or ceases to exist (None if none was found);
        ``search["scale_unstable_witness"]`` holds that point and its ``kind``.
    scale_proven : float
        Largest multiple of the box proven stable (0 if none).
    proven_box : dict
        ``{"focal": EPS, "layout": DELTA_M}``: the box proven stable, rounded down to three digits.
    search : dict
        What the search did: evaluations, starts, seed, the largest growth rate found and where.
    worst : dict
        Largest final pose error and least stable values met (found, not bounds).
    nominal : dict | None
        The analysis at one given calibration error, when one was given.
    noise : dict | None
        Pixel-noise RMS (:func:`vfcert.sim.calibration.equilibrium.pixel_noise_rms`), when a noise level was given.
    """

    focal_tolerance: float
    layout_tolerance: float
    camera: dict | None
    verdict: str
    witness: dict | None
    proof: dict | None
    scale_unstable: float | None
    scale_proven: float
    proven_box: dict
    search: dict
    worst: dict
    nominal: dict | None = None
    noise: dict | None = None

    @property
    def witness_layout_csv(self) -> str | None:
        """The witness's layout error as the CSV that ``--layout-error`` reads (None without a witness)."""
        if self.witness is None:
            return None
        rows = ["# layout error of the witness [m]: dx,dy,dz per feature point of the observer's model"]
        rows += [",".join(repr(float(v)) for v in row) for row in self.witness["layout_error"]]
        return "\n".join(rows) + "\n"

    def to_dict(self) -> dict:
        return {"focal_tolerance": self.focal_tolerance, "layout_tolerance_m": self.layout_tolerance,
                "camera": self.camera, "verdict": self.verdict, "verdict_text": VERDICTS[self.verdict],
                "witness": self.witness, "proof": self.proof, "scale_unstable": self.scale_unstable,
                "scale_proven": self.scale_proven, "proven_box": self.proven_box, "search": self.search,
                "worst": self.worst, "nominal": self.nominal, "noise": self.noise,
                "gain_independence": "the final pose error does not depend on the gains (any positive definite "
                                     "gains rest at the same pose); stability does"}

    def table(self) -> list[tuple[str, str]]:
        """Rows for a terminal table."""
        rows = [("box", f"±{100 * self.focal_tolerance:g} % focal, ±{1e3 * self.layout_tolerance:g} mm layout"),
                ("verdict", VERDICTS[self.verdict])]
        w = self.witness
        if w is not None:
            if w.get("equilibrium_kind") == "other":
                rows.append(("witness: equilibrium", "another equilibrium, "
                             + pose_text(w["distance_from_continued_mm"], w["distance_from_continued_deg"])
                             + " from the one continued from the reference"
                             + ("" if w["continued_exists"] else
                                f" (which ceases to exist at x{w['continued_t_end']:.3g} of this error)")))
            elif w.get("equilibrium_kind") == "continued":
                rows.append(("witness: equilibrium", "the one continued from the reference (the loop reaches it)"))
            rows += [("witness: focal error", f"{100 * w['focal_error']:.4g} %"),
                     ("witness: layout error", f"largest {1e3 * np.abs(w['layout_error']).max():.4g} mm "
                                               "(all 27 numbers in the JSON; --out writes them as CSV)"),
                     ("witness: final pose error", pose_text(w['translation_error_mm'], w['rotation_error_deg'])
                      + f" (Newton residual {w['residual']:.2g})"),
                     ("witness: max Re(lambda)", f"{w['max_real_eigenvalue']:.4g} 1/s")]
            cam = self.camera or {}
            if "spectral_radius" in w:
                rows.append(("witness: spectral radius", f"{w['spectral_radius']:.6g} ({cam.get('frame_rate', 0):g} "
                                                         f"Hz, delay {cam.get('delay')})"))
        p = self.proof
        if p is not None and "small_gain" in p:
            sg = p["small_gain"]
            rows += [("proof: equilibrium", f"unique within {1e3 * p['equilibrium_translation_m']:.3g} mm, "
                                            f"{math.degrees(p['equilibrium_rotation_rad']):.3g} deg of p_d "
                                            f"(contraction {p['contraction']:.3g})"),
                     ("proof: |A - A_0| blocks", ", ".join(f"{k} {v:.3g}" for k, v in p["bounds"].items())),
                     ("proof: small-gain index", ", ".join(
                         f"{k} {v['gain_estimate']:.3g} < 1 ("
                         + ("blocks D-scaled, " if v.get("method", "").startswith("D-scaled") else "")
                         + "LMI verified)" for k, v in sg.items()))]
        s = self.search
        rows.append(("search", f"{s['evaluations']} evaluations from {s['starts']} starts (seed {s['seed']}); "
                               f"largest growth rate found {s['growth_rate']:.4g} 1/s" if s.get("evaluations") else
                               s.get("note", "not run")))
        rows += [("worst final pose error found", pose_text(self.worst['translation_error_mm'],
                                                            self.worst['rotation_error_deg']) + " (found, not a bound)"),
                 ("smallest unstable scale", "none found" if self.scale_unstable is None else
                  f"x{self.scale_unstable:.3g}: ±{100 * self.scale_unstable * self.focal_tolerance:.3g} %, "
                  f"±{1e3 * self.scale_unstable * self.layout_tolerance:.3g} mm ("
                  + ("the continued equilibrium ceases to exist just beyond"
                     if self.search.get("scale_unstable_witness", {}).get("kind") == "ceases_to_exist" else
                     "the continued equilibrium is unstable there: a witness") + ")"),
                 ("largest proven scale", f"x{_round_down(self.scale_proven):.3g}"),
                 ("calibration needed", "none proven stable (unstable at exact calibration)"
                  if self.proven_box["focal"] == 0 and self.proven_box["layout"] == 0 and self.scale_proven == 0 else
                  f"±{extent_text(100 * self.proven_box['focal'])} % focal and "
                  f"±{extent_text(1e3 * self.proven_box['layout'])} mm "
                  "layout: proven stable")]
        if self.noise is not None:
            n = self.noise
            rows += [(f"pixel noise {n['noise_px']:g} px: RMS |e|", f"{n['rms_e']:.4g}"),
                     ("  RMS pose error", f"{n['rms_translation_mm']:.4g} mm, {n['rms_rotation_deg']:.4g} deg")]
            if "rms_e_bound_52prime" in n:
                rows.append(("  bound from (52')", f"{n['rms_e_bound_52prime']:.4g} (gamma_n = {n['gamma_n']:.4g})"))
        return rows


def _stability_record(K_c, K_e, po, eq, focal_error, layout_error, camera):
    """The growth-rate record of one equilibrium (as :func:`vfcert.sim.calibration.search.growth_rate` has it)."""
    fr, d = (camera["frame_rate"], camera["delay"]) if camera else (None, 0)
    A, _, _ = closed_loop_jacobian(K_c, K_e, eq, po, focal_error, layout_error)
    st = stability(A, fr, d)
    rec = {"max_real_eigenvalue": st["max_real_eigenvalue"], "growth_rate": st["max_real_eigenvalue"],
           "translation_error_mm": eq.translation_error_mm, "rotation_error_deg": eq.rotation_error_deg,
           "residual": eq.residual, "equilibrium": eq}
    if fr is not None:
        rec["spectral_radius"] = st["spectral_radius"]
        rec["growth_rate"] = max(rec["growth_rate"], fr * math.log(max(st["spectral_radius"], 1e-300)))
    return rec


def _continued_ray(K_c, K_e, p_d, R_d, po, E, D, point, camera):
    """The equilibrium continued from the reference along the ray to ``point`` (normalised), with its stability.

    Returns ``(t, record, ray)``: ``t`` the first multiple of ``point`` at which the continued
    equilibrium is unstable or ceases to exist (None if it is stable all the way), ``record`` its
    stability there (None when it ceases to exist), ``ray`` the :class:`ContinuedRay`.
    """
    eps, lay = E * point[0], (D * point[1:]).reshape(po.shape)

    def growth(t, eq):
        rec = _stability_record(K_c, K_e, po, eq, t * eps, t * lay, camera)
        return {**rec, "unstable": _is_witness(rec, camera)}
    ray = continue_equilibrium(p_d, R_d, po, eps, lay, growth=growth)
    if ray.unstable_at is not None:
        return ray.unstable_at, ray.unstable_record, ray
    return (None if ray.exists else ray.t_end), None, ray


def _continued_witness(K_c, K_e, p_d, R_d, po, E, D, rec, u, camera):
    """The witness the loop reaches, from a search's unstable point ``u`` (normalised) and its record.

    Along the ray to u the equilibrium is followed from the reference: where it turns unstable,
    that point (its continued equilibrium) is the witness; where it ceases to exist first, or stays
    stable, the search's equilibrium is kept and labelled as another equilibrium with its distance.
    Returns ``(witness record, its point, t, ray, label)``: t as :func:`_continued_ray` has it, the
    label the witness's ``equilibrium_kind`` (and, for another equilibrium, its distance).
    """
    t, rec_c, ray = _continued_ray(K_c, K_e, p_d, R_d, po, E, D, u, camera)
    whole = continue_equilibrium(p_d, R_d, po, E * u[0], (D * u[1:]).reshape(po.shape))
    if whole.exists and max(pose_distance(whole.equilibrium, rec["equilibrium"])) < 1e-6:
        # the search's own equilibrium is the continued one: the search's (most unstable) point stands
        return rec, u, t, whole, {"equilibrium_kind": "continued"}
    if rec_c is not None:  # the continued equilibrium turns unstable on the way: that point is the witness
        return rec_c, t * u, t, ray, {"equilibrium_kind": "continued"}
    ray = whole if whole.exists or whole.t_end >= ray.t_end else ray
    d_mm, d_deg = pose_distance(rec["equilibrium"], ray.equilibrium)
    label = {"equilibrium_kind": "other", "continued_exists": bool(ray.exists), "continued_t_end": float(ray.t_end),
             "distance_from_continued_mm": d_mm, "distance_from_continued_deg": d_deg}
    return rec, u, t, ray, label


def _proven_scale(prove, hi_cap, start_ok):
    """The largest t <= hi_cap (to 2 %) at which the box scaled by t is proven, doubling from 1 or halving."""
    if start_ok:
        lo, hi = 1.0, 2.0
        while hi <= hi_cap and prove(hi)["proven"]:
            lo, hi = hi, 2 * hi
        hi = min(hi, hi_cap)
    else:
        lo, hi = 0.0, 1.0
        t = 0.5
        for _ in range(30):  # halve until proven
            if prove(t)["proven"]:
                lo = t
                break
            hi, t = t, t / 2
        if lo == 0.0:
            return 0.0
    while hi - lo > 0.02 * lo:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if prove(mid)["proven"] else (lo, mid)
    return lo


def calibration_analysis(K_c: ArrayLike, K_e: ArrayLike, p_d: ArrayLike, focal_tolerance: float = DEFAULT_FOCAL_TOLERANCE,
                         layout_tolerance: float = DEFAULT_LAYOUT_TOLERANCE, frame_rate: float | None = None,
                         delay: int = 0, starts: int = 4, seed: int = 0, R_d: ArrayLike | None = None,
                         focal_error: float | None = None, layout_error: ArrayLike | None = None,
                         noise_px: float | None = None, gamma_n: float | None = None,
                         max_scale: float = 16.0, image_size: tuple | None = None) -> CalibrationAnalysis:
    """The verdict over a box of calibration errors, its witness or proof, and the two scales of the box.

    Parameters
    ----------
    K_c, K_e : array_like, shape (6, 6)
    p_d : array_like, shape (3,)
    focal_tolerance : float
        eps: the largest relative focal-length error.
    layout_tolerance : float
        delta [m]: the largest error of each coordinate of each feature point.
    frame_rate : float | None
        A camera at F Hz: the sampled loop's stability too.
    delay : int
        Latency in whole frames.
    starts : int
        Random starts of the search, besides the four first-order directions.
    seed : int
        Seed of the search.
    R_d : array_like, shape (3, 3), optional
    focal_error : float | None
        One calibration error to analyse on its own (with ``layout_error``).
    layout_error : array_like, shape (n, 3), optional
    noise_px : float | None
        Also the pixel-noise RMS (needs ``frame_rate``).
    gamma_n : float | None
        A certified gain from n to e, for the noise bound.
    max_scale : float
        The scales are searched up to this multiple of the box.
    image_size : (width, height) | None
        A finite image: a given calibration error with a feature outside it at the equilibrium is refused.

    Returns
    -------
    CalibrationAnalysis
    """
    K_c, K_e = np.asarray(K_c, float), np.asarray(K_e, float)
    p_d = np.asarray(p_d, float)
    R_d = np.eye(3) if R_d is None else np.asarray(R_d, float)
    for name, v in (("focal tolerance", focal_tolerance), ("layout tolerance", layout_tolerance)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise InvalidInputError(f"the {name} must be a finite number >= 0, got {v!r}")
    if focal_tolerance >= 0.5:
        raise InvalidInputError("the focal tolerance is a relative error and must be below 0.5 (0.02 is 2 %)")
    if layout_tolerance >= 0.05:
        raise InvalidInputError("the layout tolerance is in metres and must be below 0.05 (0.002 is 2 mm)")
    if isinstance(starts, bool) or int(starts) != starts or not 0 <= starts <= 256:
        raise InvalidInputError(f"starts must be a whole number of random search starts from 0 to 256, got {starts!r}")
    if noise_px is not None and frame_rate is None:
        raise InvalidInputError("the pixel-noise RMS is per frame: give the camera's frame rate too")
    camera = None if frame_rate is None else {"frame_rate": float(frame_rate), "delay": int(delay),
                                              "c_d": delay_constant(int(delay))}
    fr, d = (camera["frame_rate"], camera["delay"]) if camera else (None, 0)
    po = grid_features()
    E, D = float(focal_tolerance), float(layout_tolerance)
    empty = E == 0 and D == 0

    def evaluate(u):  # u on the normalised box of scale 1: (eps / E, delta / D)
        return growth_rate(K_c, K_e, p_d, R_d, po, E * u[0], (D * u[1:]).reshape(po.shape), fr, d)

    scalings: dict = {}  # the small gains' last D-scalings: the next box tries them first (a guide only)

    def prove(t, focal=E, layout=D):
        rec = prove_box(K_c, K_e, p_d, R_d, po, t * focal, t * layout, fr, d, dict(scalings))
        scalings.update(proof_scalings(rec))
        return rec

    A0, _, _ = nominal_jacobian(K_c, K_e, p_d, R_d)
    dirs = first_order_directions(p_d, R_d, po) if D > 0 else []
    witness, proof, scale_unstable, ray_point, ray_kind = None, None, None, None, None
    search: dict = {"note": "not run: the box is proven stable"}
    found = []  # evaluations met, for the worst pose error
    for sgn in dirs[:4]:
        for f in ((-1.0, 1.0) if E > 0 else (0.0,)):
            rec = evaluate(np.concatenate([[f], sgn]))
            if rec is not None:
                found.append(rec)
    zero = evaluate(np.zeros(1 + po.size))
    if zero is not None:
        found.append(zero)
    if _nominal_stability(A0, fr, d):
        verdict = "unstable"
        witness = _witness(zero, 0.0, np.zeros(po.shape), E, D, camera)
        scale_unstable, scale_proven = 0.0, 0.0
        search = {"note": "not run: unstable at exact calibration (the witness is the zero error)"}
    else:
        p1 = prove(1.0) if not empty else {"proven": True, "box": {"focal": 0.0, "layout": 0.0},
                                           "note": "the box is exact calibration: stable by the eigenvalues of A_0"}
        if p1["proven"]:
            verdict, proof = "proven_stable", p1
        else:
            s = search_box(K_c, K_e, p_d, R_d, po, E, D, fr, d, starts=starts, seed=seed, directions=dirs)
            search = {k: s[k] for k in ("growth_rate", "evaluations", "starts", "no_equilibrium", "seed")}
            search["focal_error"], search["layout_error"] = s["focal_error"], (
                None if s["layout_error"] is None else s["layout_error"].tolist())
            if s["record"] is not None:
                found.append(s["record"])
            if _is_witness(s["record"], camera):
                verdict = "unstable"
                u = np.concatenate([[s["focal_error"] / E if E > 0 else 0.0],
                                    (s["layout_error"].ravel() / D if D > 0 else np.zeros(po.size))])
                rec, point, t, _, label = _continued_witness(K_c, K_e, p_d, R_d, po, E, D, s["record"], u, camera)
                witness = {**_witness(rec, E * point[0], (D * point[1:]).reshape(po.shape), E, D, camera), **label}
                if t is not None:  # the smallest unstable scale along this ray: where the continued one is lost
                    sc = float(np.abs(u).max())
                    scale_unstable, ray_point = t * sc, t * u
                    ray_kind = "unstable" if label["equilibrium_kind"] == "continued" else "ceases_to_exist"
            else:
                verdict = "not_found"
        if scale_unstable is None and not empty:
            t = 2.0  # beyond the box: a shorter search, for an upper bound of the stable tolerance
            while t <= max_scale:
                s = search_box(K_c, K_e, p_d, R_d, po, t * E, t * D, fr, d, starts=0, seed=seed, passes=2,
                               local_iterations=0, directions=dirs)
                if _is_witness(s["record"], camera):
                    u = np.concatenate([[s["focal_error"] / E if E > 0 else 0.0],
                                        (s["layout_error"].ravel() / D if D > 0 else np.zeros(po.size))])
                    tc, rec_c, _ = _continued_ray(K_c, K_e, p_d, R_d, po, E, D, u, camera)
                    if tc is not None:
                        scale_unstable, ray_point = tc * float(np.abs(u).max()), tc * u
                        ray_kind = "unstable" if rec_c is not None else "ceases_to_exist"
                        break
                t *= 2
        scale_proven = (1.0 if empty else
                        _proven_scale(prove, min(max_scale, scale_unstable or max_scale), verdict == "proven_stable"))
    if ray_point is not None:  # the witness at the smallest unstable scale, reproducible like the box's
        # "unstable": the equilibrium continued from the reference is unstable there; "ceases_to_exist": it is
        # stable there and ends just beyond (a fold: no equilibrium near the one the loop was at)
        search["scale_unstable_witness"] = {"focal_error": float(E * ray_point[0]),
                                            "layout_error": (D * ray_point[1:]).reshape(po.shape).tolist(),
                                            "kind": ray_kind}
    # the printed box is rounded down in its printed units (% and mm) and is proven itself, a hair larger than the
    # decimals printed; the proof need not be monotone in the box, so a few smaller rounded boxes are tried, then the
    # very box the scale was proven at (not rounded). (This loop used to shrink by 1 % until a box was proven: with a
    # box the proof never closes on again, it ran on for ever. And the printed box used to be rounded down once more
    # on printing: a box proven at +-0.0332 % was followed by "calibration needed +-0.0331 %".)
    pct, mm = _proven_extent(100 * scale_proven * E), _proven_extent(1e3 * scale_proven * D)
    proven_box = {"focal": pct[0] / 100, "layout": mm[0] / 1e3}
    if proven_box["focal"] > 0 or proven_box["layout"] > 0:
        for _ in range(_ROUNDED_TRIES):
            if prove(1.0, pct[1] / 100, mm[1] / 1e3)["proven"]:
                break
            pct, mm = _proven_extent(0.99 * pct[0]), _proven_extent(0.99 * mm[0])
            proven_box = {"focal": pct[0] / 100, "layout": mm[0] / 1e3}
        else:
            proven_box = {"focal": float(scale_proven * E), "layout": float(scale_proven * D)}
    worst = {"translation_error_mm": max((r["translation_error_mm"] for r in found), default=0.0),
             "rotation_error_deg": max((r["rotation_error_deg"] for r in found), default=0.0),
             "max_real_eigenvalue": max((r["max_real_eigenvalue"] for r in found), default=-math.inf),
             "label": "the largest met by the search and the first-order directions (found, not bounds)"}
    if camera is not None:
        worst["spectral_radius"] = max((r["spectral_radius"] for r in found), default=0.0)
    nominal = None
    if focal_error is not None or layout_error is not None:
        # the equilibrium the loop reaches: continued from the reference (Newton from the reference pose can land on
        # a distant one); when the continued one ceases to exist on the way, Newton's, labelled
        ray = continue_equilibrium(p_d, R_d, po, focal_error or 0.0, layout_error)
        start = (ray.equilibrium.p, ray.equilibrium.R) if ray.exists else None
        eq = biased_equilibrium(p_d, R_d, po, focal_error or 0.0, layout_error, image_size=image_size, start=start)
        A, _, _ = closed_loop_jacobian(K_c, K_e, eq, po, focal_error or 0.0, layout_error)
        nominal = {**eq.to_dict(), "focal_error": float(focal_error or 0.0), **stability(A, fr, d),
                   "eigenvalues": sorted(np.linalg.eigvals(A).real.tolist()),
                   "equilibrium_kind": "continued" if ray.exists else "other"}
        if not ray.exists:
            nominal["continued_t_end"] = float(ray.t_end)
    noise = None if noise_px is None else pixel_noise_rms(K_c, K_e, p_d, noise_px, frame_rate, delay, R_d, gamma_n)
    return CalibrationAnalysis(E, D, camera, verdict, witness, proof, scale_unstable, float(scale_proven),
                               proven_box, search, worst, nominal, noise)
