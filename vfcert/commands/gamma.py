"""The ``gamma`` command: the gamma that given gains certify (thin over :mod:`vfcert.certify.certificate`)."""



from vfcert.commands.options import (GAIN_HELP, PD_DEFAULT, PD_HELP, add_camera_options, add_command,
                                     add_region_options, camera_from_args, camera_rows, emit, finite,
                                     parse_gain_spec, positive, refuse_pd_with_gains, region_from_args)
from vfcert.errors import InvalidInputError
from vfcert.certify.certificate import certify_gains, with_camera
from vfcert.certify.model import K
from vfcert.certify.sampled.bracket import camera_verdict

__all__ = ["add_parser", "run"]


def _gamma_region(args, region):
    from vfcert.certify.region.polytope import certify_region, linear_floor_sampled
    if args.gains or args.pd is not None:
        raise InvalidInputError("--region takes --kc and --ke (the region replaces --pd); not --gains or --pd")
    if args.kc is None or args.ke is None:
        raise InvalidInputError("give --kc SPEC --ke SPEC with --region")
    Kc, Ke = parse_gain_spec(args.kc, "--kc"), parse_gain_spec(args.ke, "--ke")
    delays = sorted({0, 1, int(args.delay or 0)})
    rc = certify_region(Kc, Ke, region, delays)
    out = {**rc.to_dict(), **linear_floor_sampled(Kc, Ke, region),
           "gamma_tight_region": None,
           "gamma_tight_region_reason": "the weighted storage is not offered for regions: no vertex theorem holds "
                                        "for it (its p-dependence is convex the wrong way)"}
    rows = [("region", ", ".join(f"{v:g}" for v in rc.region.box) + " (box)" if rc.region.box is not None
             else f"polytope of {len(rc.region.vertices)} vertices"),
            ("gamma_theorem2 over the region", f"{rc.gamma_theorem2:.10g} (exact: its largest vertex value)"),
            ("  attained at the vertex", str(rc.vertex.tolist())),
            ("  margin (min over vertices)", f"{rc.margin:.3g}")]
    for d, v in rc.min_frame_rate.items():
        rows.append((f"F_min over the region, d = {d} [Hz]", f"{v['F_min']:.6g} at {v['vertex']}"))
    rows += [("gamma_linear (sampled on a grid)", f"{out['gamma_linear_region_sampled']:.6g} "
              f"(max over {out['gamma_linear_region_points']} points: a sample, not a bound)"),
             ("gamma_tight over the region", "not offered (no vertex theorem for the weighted storage)")]
    emit(out, args.json, rows)
    return 0


def _noise(cert, args):
    """gamma_n at --gamma-w, and the frontier with --frontier (the measurement channel, (52'))."""
    out, rows = {}, []
    if args.gamma_w is not None:
        g = cert.noise_gain(args.gamma_w)
        out.update(g.to_dict())
        rows.append(("gamma_w (target motion)", f"{g.gamma_w:g}"))
        for key in ("theorem2", "tight", "linear"):
            v = getattr(g, key)
            rows.append((f"gamma_n_{key}", "no finite gamma_n at this gamma_w" if v is None else f"{v:.10g}"
                         + (" (floor, not a certificate)" if key == "linear" else "")))
    if args.frontier:
        points = cert.frontier()
        out["frontier"] = [p.to_dict() for p in points]
        for p in points:
            rows.append((f"frontier gamma_w = {p.gamma_w:.6g}", " / ".join(
                "n/a" if v is None else f"{v:.6g}" for v in (p.theorem2, p.tight, p.linear))
                + "  (gamma_n: Theorem 2 / tight / floor)"))
    return out, rows


def run(args):
    region = region_from_args(args)
    if region is not None:
        if args.gamma_w is not None or args.frontier:
            raise InvalidInputError("--gamma-w and --frontier certify the measurement channel at one reference (--pd); "
                                    "over a region there is no vertex theorem for it: drop them or give --pd")
        if args.frame_rate is not None or args.jitter is not None or args.require_stable:
            raise InvalidInputError("over a region gamma gives F_min at every vertex (for d = 0, 1 and --delay D), "
                                    "not a verdict at one frame rate: drop --frame-rate/--jitter/--require-stable, "
                                    "or give --pd for one camera's verdict")
        return _gamma_region(args, region)
    camera = None
    if args.frame_rate is not None:
        camera = camera_from_args(args)
    elif args.delay or args.jitter is not None:
        raise InvalidInputError("--delay and --jitter go with --frame-rate F")
    if args.gains:
        refuse_pd_with_gains(args)
        from vfcert.certify.files.bare import gains_from_file
        K_c, K_e, p_d, R_d, cert, _ = gains_from_file(args.gains)
        if cert is None:  # a bare file (K_c, K_e, p_d from another tool): certified here
            cert = certify_gains(K_c, K_e, p_d, R_d, camera=camera)
        elif camera is not None:
            cert = with_camera(cert, camera)
    else:
        if args.kc is None or args.ke is None:
            raise InvalidInputError("give --kc SPEC --ke SPEC (and --pd X Y Z, default 0 0 1), or --gains FILE")
        cert = certify_gains(parse_gain_spec(args.kc, "--kc"), parse_gain_spec(args.ke, "--ke"),
                             PD_DEFAULT if args.pd is None else args.pd, camera=camera)
    out, rows = cert.to_dict(), cert.summary_rows()
    if args.gamma_w is not None or args.frontier:
        out_n, rows_n = _noise(cert, args)
        out.update(out_n)
        rows += rows_n
    if args.require_stable and camera is None:
        raise InvalidInputError("--require-stable checks the camera verdict: give --frame-rate F (and --delay D)")
    if camera is not None:
        v = camera_verdict(K(cert.K_c, cert.K_e, cert.p_d, cert.R_d if cert.invariance != "exact" else None),
                           camera, cert.bounds["sampled"])
        out.update(v)
        rows += camera_rows(v)
        if args.require_stable and not v["stable_at_frame_rate"]:
            emit(out, args.json, rows)
            return 3  # for scripts: the camera verdict is NOT stable (the table says why)
    emit(out, args.json, rows)
    return 0


def add_parser(sub):
    """Register ``gamma``."""
    p = add_command(sub, "gamma", "the gamma that given gains certify (Theorem 2, tight, linear floor)",
             "vfcert gamma --pd 0 0 1 --kc 24 --ke 2.4")
    p.add_argument("--pd", nargs=3, type=finite, metavar=("X", "Y", "Z"), help=PD_HELP)
    p.add_argument("--kc", nargs="+", metavar="SPEC", help=GAIN_HELP.format("control gain K_c"))
    p.add_argument("--ke", nargs="+", metavar="SPEC", help=GAIN_HELP.format("estimation gain K_e"))
    p.add_argument("--gains", metavar="FILE", help="a gain-set file or a bare gain file instead of --pd/--kc/--ke "
                                                   "(it carries its p_d)")
    g = p.add_argument_group("measurement errors (the camera's calibration, pixel noise: (52'))")
    g.add_argument("--gamma-w", type=positive, metavar="GW",
                   help="gamma_n, the gain from the measurement error n to e, at gamma_w = GW, for every storage "
                        "and the joint linear floor")
    g.add_argument("--frontier", action="store_true", help="the gamma_w - gamma_n frontier at ten gamma_w")
    add_region_options(p)
    add_camera_options(p)
    p.add_argument("--require-stable", action="store_true",
                   help="exit 3 when the camera verdict is NOT stable (with --frame-rate; for scripts)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--quiet", action="store_true", help="no messages on stderr but errors")
    p.set_defaults(func=run)
