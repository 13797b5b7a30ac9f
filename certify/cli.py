"""The ``gamma``, ``design``, ``check`` and ``sweep`` subcommands (thin over the library)."""

import json
import math

import numpy as np

from .certificate import certify_gains
from .design import STRUCTURES, Limits, design
from .errors import InvalidInputError
from .gainfile import gainset_content, load_gainset, save_gainset
from .sweep import grid_axis, sweep

__all__ = ["add_subcommands", "parse_gain_spec", "format_table", "emit"]


def parse_gain_spec(spec, name):
    """``"24"`` -> 24 I6; ``"1,2,3,4,5,6"`` -> diag(1..6)."""
    try:
        values = [float(v) for v in str(spec).split(",")]
    except ValueError:
        raise InvalidInputError(f"{name} must be one number or six comma-separated numbers, got {spec!r}") from None
    if len(values) == 1:
        values = values * 6
    if len(values) != 6:
        raise InvalidInputError(f"{name} must be one number or six comma-separated numbers, got {len(values)}")
    if not all(math.isfinite(v) for v in values):
        raise InvalidInputError(f"{name} must be finite, got {spec!r}")
    return np.diag(values)


def format_table(rows, headers=("quantity", "value")):
    """Plain aligned text table."""
    rows = [[str(c) for c in r] for r in rows]
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]
    line = "  ".join(h.ljust(w) for h, w in zip(headers, widths))
    out = [line, "  ".join("-" * w for w in widths)]
    out += ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    return "\n".join(out)


def emit(obj, as_json, table_rows):
    if as_json:
        print(json.dumps(obj, indent=2, sort_keys=True, default=float))
    else:
        print(format_table(table_rows))


def _cert_rows(cert):
    return [
        ("gamma_theorem2", f"{cert.gamma_theorem2:.10g}"),
        ("gamma_tight", f"{cert.gamma_tight:.10g}"),
        ("gamma_linear", f"{cert.gamma_linear:.10g}"),
        ("alpha", ", ".join(f"{a:.6g}" for a in cert.alpha)),
        ("R_bar invariance", cert.invariance),
        ("margin lambda_min P(gamma_theorem2)", f"{cert.margin_theorem2:.3g}"),
        ("margin lambda_min tight LMI", f"{cert.margin_tight:.3g}"),
        ("verified", "yes" if cert.verified else "NO"),
    ]


def _limits(args):
    return Limits(kc_min=args.kc_min, kc_max=args.kc_max, ke_min=args.ke_min,
                  ke_max=args.ke_max, rate_max=args.rate_max, budget=args.budget)


def cmd_gamma(args):
    if args.gains:
        if args.kc or args.ke:
            raise InvalidInputError("give either --gains FILE or --kc/--ke, not both")
        content, cert = load_gainset(args.gains)
    else:
        if args.kc is None or args.ke is None or args.pd is None:
            raise InvalidInputError("give --pd X Y Z with --kc SPEC --ke SPEC, or --gains FILE")
        cert = certify_gains(parse_gain_spec(args.kc, "--kc"), parse_gain_spec(args.ke, "--ke"), args.pd)
    emit(cert.to_dict(), args.json, _cert_rows(cert))
    return 0


def cmd_design(args):
    limits = _limits(args)
    objective = "effort" if args.target_gamma is not None else "gamma"
    d = design(args.pd, args.structure, limits, objective, args.target_gamma, args.certificate)
    content = gainset_content(d.certificate, d.structure, d.limits, d.solver,
                              design={"objective": d.objective, "certificate": d.certificate_kind,
                                      "target_gamma": d.target_gamma, "effort": d.effort,
                                      "rate": d.rate, "iterations": d.iterations,
                                      "limit_slacks": d.limit_slacks})
    save_gainset(args.out, content)
    out = {**d.certificate.to_dict(), "structure": d.structure, "objective": d.objective,
           "certificate": d.certificate_kind, "effort": d.effort, "rate": d.rate,
           "limit_slacks": d.limit_slacks, "solver": d.solver, "file": args.out}
    rows = [("structure", d.structure), ("objective", d.objective),
            ("certificate optimised", d.certificate_kind)] + _cert_rows(d.certificate) + [
        ("effort w_c tr K_c + w_e tr K_e", f"{d.effort:.6g}"),
        ("rate lambda_max(K) [1/s]", f"{d.rate:.6g}"),
        ("diag K_c", ", ".join(f"{v:.6g}" for v in np.diag(d.certificate.K_c))),
        ("diag K_e", ", ".join(f"{v:.6g}" for v in np.diag(d.certificate.K_e))),
        ("solver", f"{d.solver['name']} {d.solver['status']} (tol {d.solver['tolerance']:g})"),
        ("written", args.out)]
    emit(out, args.json, rows)
    return 0


def cmd_check(args):
    content, cert = load_gainset(args.file)
    rows = [("file", args.file), ("sha256", content["sha256"][:16] + "..."),
            ("structure", content.get("structure"))] + _cert_rows(cert)
    emit({**cert.to_dict(), "file": args.file, "sha256": content["sha256"]}, args.json, rows)
    return 0


def cmd_sweep(args):
    xs = grid_axis(*args.x, "--x")
    ys = grid_axis(*args.y, "--y")
    zs = grid_axis(*args.z, "--z")
    res = sweep(xs, ys, zs, args.structure, _limits(args), progress=not args.quiet)
    res.save_csv(args.out)
    finite = res.gamma_theorem2[np.isfinite(res.gamma_theorem2)]
    summary = {"points": len(res.status), "certified": int(finite.size),
               "gamma_min": float(finite.min()) if finite.size else None,
               "gamma_max": float(finite.max()) if finite.size else None, "file": args.out}
    emit(summary, args.json, [(k, v) for k, v in summary.items()])
    return 0


def _add_limits(p, required=True):
    p.add_argument("--kc-max", type=float, required=required, help="upper bound on K_c's eigenvalues")
    p.add_argument("--ke-max", type=float, required=required, help="upper bound on K_e's eigenvalues")
    p.add_argument("--kc-min", type=float, help="lower bound on K_c's eigenvalues")
    p.add_argument("--ke-min", type=float, help="lower bound on K_e's eigenvalues")
    p.add_argument("--rate-max", type=float, help="closed-loop rate limit lambda_max(K) [1/s]")
    p.add_argument("--budget", type=float, help="effort budget tr(K_c) + tr(K_e)")
    p.add_argument("--structure", choices=STRUCTURES, default="scalar")


def add_subcommands(sub, pd_type):
    p = sub.add_parser("gamma", help="gamma certified by given gains")
    p.add_argument("--pd", nargs=3, type=pd_type, metavar=("X", "Y", "Z"))
    p.add_argument("--kc", help="K_c: one number (k I6) or six diagonal entries")
    p.add_argument("--ke", help="K_e: one number (k I6) or six diagonal entries")
    p.add_argument("--gains", help="a gain-set file instead of --pd/--kc/--ke")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_gamma)

    p = sub.add_parser("design", help="gains that certify the smallest gamma (or least effort)")
    p.add_argument("--pd", nargs=3, type=pd_type, metavar=("X", "Y", "Z"), required=True)
    _add_limits(p)
    p.add_argument("--target-gamma", type=float, help="minimise effort subject to gamma <= this")
    p.add_argument("--certificate", choices=("theorem2", "tight"), default="theorem2")
    p.add_argument("--out", required=True, help="gain-set file (.json, .csv or .npz)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_design)

    p = sub.add_parser("check", help="re-verify a gain-set file")
    p.add_argument("file")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("sweep", help="best gamma over a grid of reference positions, to CSV")
    p.add_argument("--x", nargs=3, type=float, default=[0.0, 0.0, 1], metavar=("LO", "HI", "N"))
    p.add_argument("--y", nargs=3, type=float, default=[0.0, 0.0, 1], metavar=("LO", "HI", "N"))
    p.add_argument("--z", nargs=3, type=float, default=[0.5, 2.0, 4], metavar=("LO", "HI", "N"))
    _add_limits(p)
    p.add_argument("--out", required=True, help="CSV file")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_sweep)
