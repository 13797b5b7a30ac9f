"""The ``design`` command: the gains that certify the smallest gamma, or the least effort for a target."""


import numpy as np

from vfcert.commands.options import (PD_DEFAULT, PD_HELP, add_camera_options, add_command, add_limits_options,
                                     add_region_options, camera_from_args, camera_rows, emit, finite,
                                     limits_from_args, positive, region_from_args)
from vfcert.errors import InvalidInputError
from vfcert.certify.design.gains import CERTIFICATES, design
from vfcert.certify.files.gainset import GainSet, check_gainset_path
from vfcert.certify.files.formats import format_help
from vfcert.certify.model import K
from vfcert.certify.sampled.bracket import camera_verdict

__all__ = ["add_parser", "run"]


def _region_text(region):
    """``x -0.1 .. 0.1, y -0.1 .. 0.1, z 0.8 .. 1.2 m (box)`` or ``polytope of 5 vertices`` (not a dict)."""
    if region.get("box") is not None:
        b = region["box"]
        return ", ".join(f"{a} {b[2 * i]:g} .. {b[2 * i + 1]:g}" for i, a in enumerate("xyz")) + " m (box)"
    return f"polytope of {len(region['vertices'])} vertices [m]"


_REAL_LOOP_ONLY = ("level", "radius", "focal_length", "image_size", "no_image", "min_depth", "features")


def _real_loop_spec(args):
    """The :class:`~vfcert.certify.design.realloop.design.RealLoop` of ``--real-loop`` and its options, or None."""
    given = [n for n in _REAL_LOOP_ONLY if getattr(args, n) not in (None, False)]
    if not args.real_loop:
        if given:
            raise InvalidInputError(f"--{given[0].replace('_', '-')} goes with --real-loop")
        return None
    from vfcert.camera import read_features
    from vfcert.certify.design.realloop.record import DEFAULT_IMAGE_SIZE, DEFAULT_MIN_DEPTH, RealLoop
    if args.noise_gain_max is not None or args.region is not None or args.region_file is not None:
        raise InvalidInputError("--real-loop designs at one reference position: not with --noise-gain-max, --region "
                                "or --region-file")
    if args.certificate != "theorem2":
        raise InvalidInputError("--real-loop proves the real loop with Theorem 2's storage: drop --certificate tight")
    asked = [o for o, v in (("--level", args.level), ("--radius", args.radius), ("--target-gamma", args.target_gamma))
             if v is not None]
    if len(asked) != 1:
        raise InvalidInputError("--real-loop takes exactly one of --level C, --radius MM DEG or --target-gamma G"
                                + (f" (given: {', '.join(asked)})" if asked else ""))
    if args.no_image and args.image_size:
        raise InvalidInputError("give either --image-size or --no-image, not both")
    size = None if args.no_image else tuple(args.image_size or DEFAULT_IMAGE_SIZE)
    return RealLoop(level=args.level, radius=None if args.radius is None else tuple(args.radius),
                    target_gamma=args.target_gamma, focal_length=args.focal_length or 800.0, image_size=size,
                    min_depth=DEFAULT_MIN_DEPTH if args.min_depth is None else args.min_depth,
                    features=read_features(args.features) if args.features else None)


def _real_loop_rows(r):
    """The table rows of a real-loop design's record."""
    nb = r["n_bound"]
    what = {"level": "the level", "radius": "the radius", "target_gamma": "the target"}[r["mode"]]
    req = r["required"]
    asked = (f"{req['radius_mm']:g} mm and {req['radius_deg']:g} deg: level {req['level']:.6g}" if r["mode"] == "radius"
             else f"level {req['level']:.6g}" if r["mode"] == "level" else f"local gamma <= {req['target_gamma']:g}")
    return [("real loop: asked", f"{what}, {asked}"),
            ("  proven level c (V <= c)", f"{r['level']:.6g}: {r['radius_translation_mm']:.4g} mm or "
                                          f"{r['radius_rotation_deg']:.4g} deg; binds: {r['binding']}"),
            ("  |n|/|e_e| on it", f"proven <= {r['rho']:.6g} (rho(c); |J0^+ (J - J0)| <= {nb['e_bound']:.3g} < 1)"),
            ("  decay (V decreases)", f"rho* {r['rho_star']:.6g} >= rho; least eigenvalue {r['decay_min_eigenvalue']:.3g} "
                                      f"at tau {r['decay_tau']:.4g}"),
            ("  local gamma of the real loop", f"{r['local_gamma']:.10g} (eigenvalues checked at tau "
                                               f"{r['local_gamma_tau']:.4g}; the SDP's {r['solver_gamma']:.10g})"),
            ("  features in view, deep enough", f"up to level {r['visibility_level']:.6g} (proven; binds: "
                                                f"{r['visibility_binding']})")]


def run(args):
    if args.out is not None:
        check_gainset_path(args.out)  # before the solve, not after
    limits = limits_from_args(args)
    real_loop = _real_loop_spec(args)
    objective = "effort" if args.target_gamma is not None and real_loop is None else "gamma"
    camera = None
    if args.frame_rate is not None:
        camera = camera_from_args(args)
    elif args.delay or args.jitter is not None or args.stability_margin is not None:
        raise InvalidInputError("--delay, --jitter and --stability-margin go with --frame-rate F")
    mu = 0.8 if args.stability_margin is None else args.stability_margin
    if not 0 < mu < 1:
        raise InvalidInputError(f"--stability-margin must be in (0, 1), got {mu:g}")
    region = region_from_args(args)
    p_d = PD_DEFAULT if args.pd is None else args.pd  # without --region: the one default of every command
    if args.noise_gain_max is not None:
        from vfcert.certify.design.noise import noise_design
        if region is not None or camera is not None or args.target_gamma is not None:
            raise InvalidInputError("--noise-gain-max goes with --pd (not with --region, --frame-rate or "
                                    "--target-gamma yet)")
        d = noise_design(p_d, args.noise_gain_max, args.structure, limits, args.certificate)
    elif region is not None:
        from vfcert.certify.design.region import region_design
        if args.pd is not None:
            raise InvalidInputError("--region replaces --pd: give one of them")
        if args.certificate != "theorem2":
            raise InvalidInputError("a region design certifies with Theorem 2's storage (the weighted storage "
                                    "has no vertex theorem): drop --certificate tight")
        d = region_design(region, args.structure, limits, objective, args.target_gamma, camera, mu)
    else:
        d = design(p_d, args.structure, limits, objective, None if real_loop else args.target_gamma,
                   args.certificate, camera=camera, stability_margin=mu, real_loop=real_loop)
    if args.out is not None:
        GainSet.from_design(d).save(args.out)
    out = {**d.certificate.to_dict(), "structure": d.structure, "objective": d.objective,
           "certificate": d.certificate_kind, "effort": d.effort, "rate": d.rate,
           "limit_slacks": d.limit_slacks, "solver": d.solver, "file": args.out}
    point = d.certificate.summary_rows()
    if d.region is not None:  # the point certificate is at the box's centre: the region's numbers lead
        point = [(f"at the box's centre: {k}", v) for k, v in point]
    rows = [("structure", d.structure), ("objective", d.objective),
            ("certificate optimised", d.certificate_kind)] + point + [
        ("effort w_c tr K_c + w_e tr K_e", f"{d.effort:.6g}"),
        ("rate lambda_max(K) [1/s]", f"{d.rate:.6g}"),
        ("diag K_c", ", ".join(f"{v:.6g}" for v in np.diag(d.certificate.K_c))),
        ("diag K_e", ", ".join(f"{v:.6g}" for v in np.diag(d.certificate.K_e))),
        ("solver", f"{d.solver['name']} {d.solver['status']} (tol {d.solver['tolerance']:g})"),
        ("written", args.out if args.out is not None else "nothing (no --out)")]
    if d.camera is not None:
        c = d.certificate
        v = camera_verdict(K(c.K_c, c.K_e, c.p_d), c.camera, c.bounds["sampled"])
        out.update({"camera": d.camera, **v})
        rows[-1:-1] = [("camera rate bound mu c_d F [1/s]",
                        f"{d.camera['rate_bound']:.6g} (mu = {d.camera['stability_margin']:g})")] \
            + camera_rows(v)
    if d.noise is not None:
        out["noise"] = d.noise
        rows[-1:-1] = [("noise_gain_max G", f"{d.noise['noise_gain_max']:g}"),
                       ("certified (gamma_w, gamma_n)", f"({d.noise['gamma_w']:.10g}, {d.noise['gamma_n']:.10g}) "
                                                        f"with {d.noise['storage']}'s storage")]
    if d.real_loop is not None:
        out["real_loop"] = d.real_loop
        rows[3:3] = _real_loop_rows(d.real_loop)
    if d.region is not None:
        r = d.region.to_dict()
        out.update(r)
        fmin = r.get("min_frame_rate_region") or {}
        rows[3:3] = [("region", _region_text(r["region"])),
                     ("gamma_theorem2 over the region", f"{r['gamma_theorem2_region']:.10g} at the vertex "
                                                        f"{r['gamma_theorem2_region_vertex']}"),
                     *[(f"F_min over the region, d = {k} [Hz]", f"{v:.6g} at {r['min_frame_rate_region_vertex'][k]}")
                       for k, v in fmin.items()],
                     ("rate lambda_max(K), worst vertex [1/s]", f"{d.rate:.6g}")]
    emit(out, args.json, rows)
    return 0


def add_parser(sub):
    """Register ``design``."""
    p = add_command(sub, "design", "gains that certify the smallest gamma (or the least effort for a target)",
             "vfcert design --pd 0 0 1 --structure diagonal --kc-max 100 --ke-max 100 "
             "--rate-max 60 --out gains.json")
    p.add_argument("--pd", nargs=3, type=finite, metavar=("X", "Y", "Z"), help=PD_HELP + " (or --region)")
    add_region_options(p)
    add_limits_options(p)
    p.add_argument("--target-gamma", type=positive, metavar="G",
                   help="minimise the effort subject to gamma <= G (instead of minimising gamma); with --real-loop: "
                        "the gains with the largest proven level on which the local gamma is <= G")
    p.add_argument("--certificate", choices=CERTIFICATES, default="theorem2",
                   help="the certificate the design optimises: theorem2 (one SDP) or tight "
                        "(weighted storage, alternating SDPs) (default theorem2)")
    add_camera_options(p)
    _add_real_loop_options(p)
    p.add_argument("--noise-gain-max", type=positive, metavar="G",
                   help="minimise gamma_w subject to gamma_n <= G (the measurement channel, (52')); G >= 1")
    p.add_argument("--stability-margin", type=positive, metavar="MU",
                   help="with --frame-rate: lambda_max(K) <= MU c_d F, MU in (0, 1) (default 0.8)")
    p.add_argument("--out", metavar="FILE",
                   help="gain-set file: " + format_help() + " (without it the design is printed and nothing written)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--quiet", action="store_true", help="no messages on stderr but errors")
    p.set_defaults(func=run)


def _add_real_loop_options(p):
    """``--real-loop`` and its region and camera (those of ``vfcert roa``)."""
    g = p.add_argument_group("real loop (the image's linearisation error n as part of the state, as vfcert roa)")
    g.add_argument("--real-loop", action="store_true",
                   help="minimise the proven local L2 gain of the real loop on a level (--level or --radius), or "
                        "find the largest proven level with local gamma <= G (--target-gamma); re-verified from the "
                        "gains by vfcert roa's proof")
    g.add_argument("--level", type=positive, metavar="C", help="the required level c of Theorem 2's storage, 0 < c < 1")
    g.add_argument("--radius", nargs=2, type=finite, metavar=("MM", "DEG"),
                   help="the required region as the pure translation [mm] and rotation [deg] it must contain")
    g.add_argument("--focal-length", type=positive, metavar="PX", help="focal length lambda [px] (default 800)")
    g.add_argument("--image-size", nargs=2, type=positive, metavar=("W", "H"),
                   help="the image [px], centred on the principal point (default 640 480)")
    g.add_argument("--no-image", action="store_true", help="an unbounded image (only the depth limits the region)")
    g.add_argument("--min-depth", type=positive, metavar="Z", help="least depth of a feature point [m] (default 0.1)")
    g.add_argument("--features", metavar="CSV",
                   help="the target's points: rows x,y,z [m] in its frame (default the 3x3 grid of pitch 0.1 m)")
