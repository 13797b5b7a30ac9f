"""The ``gamma``, ``design``, ``check`` and ``sweep`` subcommands (thin over the library)."""

import argparse
import os
import sys

import numpy as np

from vfcert.cliutil import (add_camera_options, add_workers_options, emit, finite, incomplete_exit,
                            parse_gain_spec, positive)
from vfcert.errors import InvalidInputError
from .certificate import certify_gains, with_camera
from .design import CERTIFICATES, STRUCTURES, design
from .gainfile import GainSet, check_gainset_path, load_gainset
from .gainformats import EXTENSIONS, format_help
from .limits import Limits
from .model import K
from .sampled import Camera, camera_verdict
from .schedule_cli import add_subcommands as add_schedule
from .sweep import MAX_POINTS, check_grid_size, grid_axis, sweep

__all__ = ["add_subcommands"]

def _limits(args):
    return Limits(kc_min=args.kc_min, kc_max=args.kc_max, ke_min=args.ke_min,
                  ke_max=args.ke_max, rate_max=args.rate_max, budget=args.budget)


def _region(args):
    """The region of --region / --region-file, or None."""
    from .region import box_region, load_region
    if args.region is not None and args.region_file is not None:
        raise InvalidInputError("give --region (a box) or --region-file (a polytope), not both")
    if args.region is not None:
        return box_region(args.region)
    if args.region_file is not None:
        return load_region(args.region_file)
    return None


def _gamma_region(args, region):
    from .region import certify_region, linear_floor_sampled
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


def cmd_gamma(args):
    region = _region(args)
    if region is not None:
        if args.gamma_w is not None or args.frontier:
            raise InvalidInputError("--gamma-w and --frontier certify the measurement channel at one reference (--pd); "
                                    "over a region there is no vertex theorem for it: drop them or give --pd")
        return _gamma_region(args, region)
    camera = None
    if args.frame_rate is not None:
        camera = _camera(args)
    elif args.delay or args.jitter is not None:
        raise InvalidInputError("--delay and --jitter go with --frame-rate F")
    if args.gains:
        if args.kc or args.ke:
            raise InvalidInputError("give either --gains FILE or --kc/--ke, not both")
        from .bare_gains import gains_from_file
        K_c, K_e, p_d, R_d, cert, _ = gains_from_file(args.gains)
        if cert is None:  # a bare file (K_c, K_e, p_d from another tool): certified here
            cert = certify_gains(K_c, K_e, p_d, R_d, camera=camera)
        elif camera is not None:
            cert = with_camera(cert, camera)
    else:
        if args.kc is None or args.ke is None or args.pd is None:
            raise InvalidInputError("give --pd X Y Z with --kc SPEC --ke SPEC, or --gains FILE")
        cert = certify_gains(parse_gain_spec(args.kc, "--kc"), parse_gain_spec(args.ke, "--ke"), args.pd,
                             camera=camera)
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
        rows += _camera_rows(v)
        if args.require_stable and not v["stable_at_frame_rate"]:
            emit(out, args.json, rows)
            return 3  # for scripts: the camera verdict is NOT stable (the table says why)
    emit(out, args.json, rows)
    return 0


def _camera(args):
    if args.delay is not None and args.delay < 0:
        raise InvalidInputError(f"--delay must be a whole number of frames >= 0, got {args.delay}")
    return Camera(args.frame_rate, args.delay or 0, args.jitter)


def _camera_rows(v):
    # the camera, F_min at its delay and the bracket are the sampled kind's own rows
    rows = [("F_min (d = 0 / d = 1) [Hz]", f"{v['min_frame_rate_d0']:.6g} / {v['min_frame_rate_d1']:.6g}"),
            ("stable at this frame rate", "yes" if v["stable_at_frame_rate"] else "NO"),
            ("verdict", v["verdict"])]
    if "jitter_note" in v:
        rows.append(("jitter", v["jitter_note"]))
    return rows


def cmd_design(args):
    if args.out is not None:
        check_gainset_path(args.out)  # before the solve, not after
    limits = _limits(args)
    objective = "effort" if args.target_gamma is not None else "gamma"
    camera = None
    if args.frame_rate is not None:
        camera = _camera(args)
    elif args.delay or args.jitter is not None or args.stability_margin is not None:
        raise InvalidInputError("--delay, --jitter and --stability-margin go with --frame-rate F")
    mu = 0.8 if args.stability_margin is None else args.stability_margin
    if not 0 < mu < 1:
        raise InvalidInputError(f"--stability-margin must be in (0, 1), got {mu:g}")
    region = _region(args)
    if args.noise_gain_max is not None:
        from .noise_design import noise_design
        if region is not None or camera is not None or args.target_gamma is not None or args.pd is None:
            raise InvalidInputError("--noise-gain-max goes with --pd (not with --region, --frame-rate or "
                                    "--target-gamma yet)")
        d = noise_design(args.pd, args.noise_gain_max, args.structure, limits, args.certificate)
    elif region is not None:
        from .region_design import region_design
        if args.pd is not None:
            raise InvalidInputError("--region replaces --pd: give one of them")
        if args.certificate != "theorem2":
            raise InvalidInputError("a region design certifies with Theorem 2's storage (the weighted storage "
                                    "has no vertex theorem): drop --certificate tight")
        d = region_design(region, args.structure, limits, objective, args.target_gamma, camera, mu)
    elif args.pd is None:
        raise InvalidInputError("give --pd X Y Z, or --region (a box) or --region-file (a polytope)")
    else:
        d = design(args.pd, args.structure, limits, objective, args.target_gamma, args.certificate,
                   camera=camera, stability_margin=mu)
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
            + _camera_rows(v)
    if d.noise is not None:
        out["noise"] = d.noise
        rows[-1:-1] = [("noise_gain_max G", f"{d.noise['noise_gain_max']:g}"),
                       ("certified (gamma_w, gamma_n)", f"({d.noise['gamma_w']:.10g}, {d.noise['gamma_n']:.10g}) "
                                                        f"with {d.noise['storage']}'s storage")]
    if d.region is not None:
        r = d.region.to_dict()
        out.update(r)
        fmin = r.get("min_frame_rate_region") or {}
        rows[3:3] = [("region", str(r["region"])),
                     ("gamma_theorem2 over the region", f"{r['gamma_theorem2_region']:.10g} at the vertex "
                                                        f"{r['gamma_theorem2_region_vertex']}"),
                     *[(f"F_min over the region, d = {k} [Hz]", f"{v:.6g} at {r['min_frame_rate_region_vertex'][k]}")
                       for k, v in fmin.items()],
                     ("rate lambda_max(K), worst vertex [1/s]", f"{d.rate:.6g}")]
    emit(out, args.json, rows)
    return 0


def _dataset_row(args):
    """``(dataset, row, certificate, region, camera record)`` of a sweep or schedule row, re-verified."""
    from vfcert.dataset import Dataset
    from .sweep_dataset import row_certificate
    ds = Dataset.open(args.file)  # a folder that is no dataset is said to be none
    kind = ds.manifest.get("kind")
    if kind not in ("sweep", "schedule"):
        raise InvalidInputError(f"{args.file} is a {kind} dataset; its rows are not gain sets")
    if args.row is None:
        raise InvalidInputError(f"{args.file} is a {kind} dataset folder: give --row I")
    row = ds.row(args.row)
    where = f"{args.file} row {args.row}"
    if kind == "sweep":
        return ds, row, row_certificate(row, where), None, None
    from .schedule import leaf_certificate, verify_tiling
    verify_tiling(sorted(ds.all_rows(), key=lambda r: r["row"]), ds.manifest["spec"]["box"], args.file)
    return (ds, row, *leaf_certificate(row, ds.manifest["spec"], where))


def cmd_check(args):
    if os.path.isdir(args.file):
        ds, row, cert, region, _ = _dataset_row(args)
        out = {**cert.to_dict(), "dataset": args.file, "row": args.row}
        rows = [("dataset", args.file), ("row", args.row)] + cert.summary_rows()
        if region is not None:
            out.update(region.to_dict())
            rows += [("box", str(region.region.box)),
                     ("gamma_theorem2 over the box", f"{region.gamma_theorem2:.10g}: re-verified at every vertex")]
        emit(out, args.json, rows)
        return 0
    if args.row is not None:
        raise InvalidInputError("--row goes with a dataset folder, not a gain-set file")
    content, cert = load_gainset(args.file)
    rows = [("file", args.file), ("sha256", content["sha256"][:16] + "..."),
            ("structure", content.get("structure"))] + cert.summary_rows()
    out = {**cert.to_dict(), "file": args.file, "sha256": content["sha256"]}
    if content.get("camera"):
        out["camera"] = content["camera"]
        rows += [("camera record", "re-verified")]
    if content.get("region"):
        r = content["region"]
        out["region"] = r
        rows += [("region", ", ".join(f"{k} {v}" for k, v in r.items() if k in ("box", "vertices"))),
                 ("gamma_theorem2 over the region", f"{r['gamma_theorem2']:.10g}: re-verified at every vertex")]
    if content.get("real_loop"):
        rl = content["real_loop"]
        out["real_loop"] = rl
        size = rl["camera"]["image_size"]
        rows += [("region of attraction", f"V <= {rl['level']:.6g} (binds: {rl['binding']}), |n|/|e_e| <= "
                  f"{rl['rho']:.6g} <= rho* {rl['rho_star']:.6g}: re-verified for the "
                  + (f"{size[0]:g}x{size[1]:g} px" if size else "unbounded") + f" image at "
                  f"{rl['camera']['focal_length']:g} px")]
    emit(out, args.json, rows)
    return 0


def cmd_certify(args):
    """Certify the gains of a bare file (or re-verify a gain set) and write a verified gain-set file."""
    from .bare_gains import gains_from_file
    check_gainset_path(args.out)
    K_c, K_e, p_d, R_d, cert, _ = gains_from_file(args.file)
    if cert is None:
        cert = certify_gains(K_c, K_e, p_d, R_d)
    GainSet(certificate=cert, design={"certified_from": os.path.basename(args.file)}).save(args.out)
    emit({**cert.to_dict(), "source": args.file, "file": args.out}, args.json,
         [("source", args.file)] + cert.summary_rows() + [("written", args.out)])
    return 0


def cmd_export(args):
    from .limits import Limits
    check_gainset_path(args.out)
    ds, row, cert, region, camera = _dataset_row(args)
    spec = ds.manifest["spec"]
    GainSet(certificate=cert, structure=spec["structure"], limits=Limits.from_dict(spec["limits"]),
            design={ds.manifest["kind"]: args.file, "row": args.row}, camera=camera, region=region).save(args.out)
    emit({**cert.to_dict(), "file": args.out}, args.json, cert.summary_rows() + [("written", args.out)])
    return 0


def _sweep_dataset(args):
    from .sweep_dataset import run_sweep, sweep_spec
    spec = sweep_spec(args.x, args.y, args.z, args.structure, _limits(args))
    ds, summary = run_sweep(args.out, spec, args.chunk_size, args.workers, args.scheduler,
                            progress=not args.quiet, max_points=args.max_points,
                            cluster_timeout=args.cluster_timeout)
    if not args.quiet:
        sys.stderr.write(summary.line() + "\n")
    out = {"dataset": args.out, "chunks": summary.chunks, "skipped": summary.skipped,
           "failed": summary.failed, "rows": summary.rows, "seconds": summary.seconds,
           "workers": summary.workers, "complete": ds.complete, "rows_in_dataset": ds.n_rows}
    emit(out, args.json, list(out.items()))
    return incomplete_exit(ds, "sweep")


def cmd_sweep(args):
    if not args.out.lower().endswith(".csv"):
        return _sweep_dataset(args)
    if args.workers is not None or args.scheduler is not None:
        raise InvalidInputError("--workers and --scheduler write a dataset folder: give --out DIR/, not a CSV")
    from vfcert.io import check_output_file
    check_output_file(args.out)  # refused now, not after the sweep
    max_points = MAX_POINTS if args.max_points is None else args.max_points
    check_grid_size(int(min(args.x[2], 1e18)) * int(min(args.y[2], 1e18)) * int(min(args.z[2], 1e18))
                    if all(a[2] >= 1 for a in (args.x, args.y, args.z)) else 0, max_points)
    xs = grid_axis(*args.x, "--x", max_points=max_points)
    ys = grid_axis(*args.y, "--y", max_points=max_points)
    zs = grid_axis(*args.z, "--z", max_points=max_points)
    res = sweep(xs, ys, zs, args.structure, _limits(args), progress=not args.quiet,
                max_points=max_points)
    res.save_csv(args.out)
    finite = res.gamma_theorem2[np.isfinite(res.gamma_theorem2)]
    summary = {"points": len(res.status), "certified": int(finite.size),
               "gamma_min": float(finite.min()) if finite.size else None,
               "gamma_max": float(finite.max()) if finite.size else None, "file": args.out}
    emit(summary, args.json, [(k, v) for k, v in summary.items()])
    return 0


_PD_HELP = "reference position p_d of the object in the camera frame [m], z > 0"
_GAIN_HELP = ("{}: one number k (k I6), six comma-separated numbers (the diagonal) or 36 (the matrix, row-major) "
              "[1/s]")


def _add_limits(p, required=True):
    g = p.add_argument_group("limits (eigenvalue bounds on the gains, in 1/s)")
    g.add_argument("--kc-max", type=positive, required=required, metavar="K",
                   help="upper bound on K_c's eigenvalues")
    g.add_argument("--ke-max", type=positive, required=required, metavar="K",
                   help="upper bound on K_e's eigenvalues")
    g.add_argument("--kc-min", type=positive, metavar="K", help="lower bound on K_c's eigenvalues")
    g.add_argument("--ke-min", type=positive, metavar="K", help="lower bound on K_e's eigenvalues")
    g.add_argument("--rate-max", type=positive, metavar="R",
                   help="closed-loop rate limit lambda_max(K) [1/s]")
    g.add_argument("--budget", type=positive, metavar="B",
                   help="effort budget tr(K_c) + tr(K_e) [1/s]")
    p.add_argument("--structure", choices=STRUCTURES, default="scalar",
                   help="gain structure: scalar (k I6), diagonal, block (3x3 blocks) or full "
                        "(K_c any SPD); K_e's rotation block is always k I3 (default scalar)")


def _add_region(p):
    g = p.add_argument_group("region (instead of --pd: every reference position of a box or a polytope)")
    g.add_argument("--region", nargs=6, type=finite, metavar=("XMIN", "XMAX", "YMIN", "YMAX", "ZMIN", "ZMAX"),
                   help="a box of reference positions [m], z > 0: Theorem 2's gamma over it (exact: the worst "
                        "vertex) and F_min at its worst vertex")
    g.add_argument("--region-file", metavar="FILE",
                   help='a convex polytope of reference positions: JSON {"vertices": [[x, y, z], ...]}')


def _sub(sub, name, help_, example):
    return sub.add_parser(name, help=help_, description=help_ + ".",
                          epilog="example:\n  " + example,
                          formatter_class=argparse.RawDescriptionHelpFormatter)


def add_subcommands(sub):
    """Register ``gamma``, ``design``, ``check``, ``export``, ``sweep`` and ``schedule``."""
    p = _sub(sub, "gamma", "the gamma that given gains certify (Theorem 2, tight, linear floor)",
             "vfcert gamma --pd 0 0 1 --kc 24 --ke 2.4")
    p.add_argument("--pd", nargs=3, type=finite, metavar=("X", "Y", "Z"), help=_PD_HELP)
    p.add_argument("--kc", metavar="SPEC", help=_GAIN_HELP.format("control gain K_c"))
    p.add_argument("--ke", metavar="SPEC", help=_GAIN_HELP.format("estimation gain K_e"))
    p.add_argument("--gains", metavar="FILE", help="a gain-set file instead of --pd/--kc/--ke")
    g = p.add_argument_group("measurement errors (the camera's calibration, pixel noise: (52'))")
    g.add_argument("--gamma-w", type=positive, metavar="GW",
                   help="gamma_n, the gain from the measurement error n to e, at gamma_w = GW, for every storage "
                        "and the joint linear floor")
    g.add_argument("--frontier", action="store_true", help="the gamma_w - gamma_n frontier at ten gamma_w")
    _add_region(p)
    add_camera_options(p)
    p.add_argument("--require-stable", action="store_true",
                   help="exit 3 when the camera verdict is NOT stable (with --frame-rate; for scripts)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--quiet", action="store_true", help="no messages on stderr but errors")
    p.set_defaults(func=cmd_gamma)

    p = _sub(sub, "design", "gains that certify the smallest gamma (or the least effort for a target)",
             "vfcert design --pd 0 0 1 --structure diagonal --kc-max 100 --ke-max 100 "
             "--rate-max 60 --out gains.json")
    p.add_argument("--pd", nargs=3, type=finite, metavar=("X", "Y", "Z"), help=_PD_HELP + " (or --region)")
    _add_region(p)
    _add_limits(p)
    p.add_argument("--target-gamma", type=positive, metavar="G",
                   help="minimise the effort subject to gamma <= G (instead of minimising gamma)")
    p.add_argument("--certificate", choices=CERTIFICATES, default="theorem2",
                   help="the certificate the design optimises: theorem2 (one SDP) or tight "
                        "(weighted storage, alternating SDPs) (default theorem2)")
    add_camera_options(p)
    p.add_argument("--noise-gain-max", type=positive, metavar="G",
                   help="minimise gamma_w subject to gamma_n <= G (the measurement channel, (52')); G >= 1")
    p.add_argument("--stability-margin", type=positive, metavar="MU",
                   help="with --frame-rate: lambda_max(K) <= MU c_d F, MU in (0, 1) (default 0.8)")
    p.add_argument("--out", metavar="FILE",
                   help="gain-set file: " + format_help() + " (without it the design is printed and nothing written)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--quiet", action="store_true", help="no messages on stderr but errors")
    p.set_defaults(func=cmd_design)

    p = _sub(sub, "check", "re-verify a gain-set file (" + ", ".join(EXTENSIONS) + ")",
             "vfcert check gains.json    # exit 0 when it re-verifies, 2 with the reason")
    p.add_argument("file", help="the gain-set file, or a sweep or schedule dataset folder with --row")
    p.add_argument("--row", type=int, metavar="I", help="the row of a sweep or schedule dataset to re-verify")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=cmd_check)

    p = _sub(sub, "certify", "certify the gains of a file another tool wrote (K_c, K_e, p_d in .mat, .npz, .json, "
                             "ROS 2 .yaml or .csv) and write a verified gain-set file",
             "vfcert certify gains_from_matlab.mat --out gains.json")
    p.add_argument("file", help="a bare file holding K_c, K_e and p_d (or a vfcert gain set, re-verified)")
    p.add_argument("--out", required=True, metavar="FILE", help="the gain-set file to write (" + ", ".join(EXTENSIONS) + ")")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=cmd_certify)

    p = _sub(sub, "export", "write one row of a sweep or schedule dataset as a gain-set file",
             "vfcert export grid/ --row 17 --out gains.yaml")
    p.add_argument("file", metavar="DATASET", help="a sweep or schedule dataset folder")
    p.add_argument("--row", type=int, required=True, metavar="I", help="the row to export")
    p.add_argument("--out", required=True, metavar="FILE",
                   help="gain-set file: " + format_help())
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=cmd_export)

    p = _sub(sub, "sweep", "best Theorem 2 gamma over a grid of reference positions, to CSV",
             "vfcert sweep --x -0.5 0.5 5 --z 0.5 2 4 --kc-max 24 --ke-max 2.4 --out grid.csv")
    for axis, default in (("x", [0.0, 0.0, 1]), ("y", [0.0, 0.0, 1]), ("z", [0.5, 2.0, 4])):
        p.add_argument(f"--{axis}", nargs=3, type=finite, default=default, metavar=("LO", "HI", "N"),
                       help=f"grid of {axis}_d [m]: N values from LO to HI (default "
                            f"{default[0]:g} {default[1]:g} {default[2]:g})")
    _add_limits(p)
    p.add_argument("--max-points", type=int, default=None, metavar="N",
                   help=f"refuse grids of more than N points (default {MAX_POINTS:,} for a CSV, "
                        "1e8 for a dataset)")
    p.add_argument("--out", required=True, metavar="FILE.csv|DIR",
                   help="a CSV file (small grids, in memory), or a dataset folder: one Parquet file a "
                        "chunk and a manifest, every row a certified gain set, resumable")
    add_workers_options(p, 1000, "dataset: poses")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=cmd_sweep)
    add_schedule(sub, _add_limits, _limits)
