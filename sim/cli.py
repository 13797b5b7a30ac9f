"""The ``simulate`` subcommand (thin over :mod:`sim.api`)."""


import numpy as np

from certify.certificate import certify_gains
from certify.cli import emit, parse_gain_spec
from certify.errors import InvalidInputError, VfcertError
from certify.gainfile import load_gainset
from certify.model import K
from .api import simulate
from .loop import LoopConfig
from .result import check_l2
from .scenarios import (PaperScenario, SinusoidScenario, StaticScenario, load_trajectory_csv,
                        worst_case)

__all__ = ["add_subcommands", "make_scenario"]


def make_scenario(name, K_mat, duration=None, eps=0.02, trajectory=None):
    if trajectory:
        return load_trajectory_csv(trajectory)
    d = 8.0 if duration is None else duration
    if d <= 0:
        raise InvalidInputError(f"duration must be positive, got {d:g}")
    if name == "paper":
        return PaperScenario(duration=d)
    if name == "worst-case":
        return worst_case(K_mat, eps=eps, duration=d)
    if name == "sinusoid":
        return SinusoidScenario(duration=d)
    if name == "static":
        return StaticScenario(duration=d)
    raise InvalidInputError(f"unknown scenario {name!r}")


def cmd_simulate(args):
    if args.gains:
        content, cert = load_gainset(args.gains)
        Kc, Ke, p_d = cert.K_c, cert.K_e, cert.p_d
    else:
        if args.kc is None or args.ke is None:
            raise InvalidInputError("give --gains FILE or --kc SPEC --ke SPEC")
        Kc, Ke = parse_gain_spec(args.kc, "--kc"), parse_gain_spec(args.ke, "--ke")
        p_d = np.array(args.pd if args.pd else [0.0, 0.0, 1.0])
        cert = None
        try:
            cert = certify_gains(Kc, Ke, p_d)
        except VfcertError:
            cert = None  # simulate anyway: nothing certified, no slack reported
    sc = make_scenario(args.scenario, K(Kc, Ke, p_d), args.duration, eps=args.eps,
                       trajectory=args.trajectory)
    cfg = LoopConfig(step=args.step, frame_rate=args.frame_rate, noise_px=args.noise or 0.0,
                     focal_length=args.focal_length,
                     image_size=tuple(args.image_size) if args.image_size else None)
    r = simulate(Kc, Ke, p_d, sc, cfg, progress=not args.quiet)
    out = {**r.summary, "status": r.status, "scenario": sc.name}
    if cert is not None:
        l2 = check_l2(r, cert, "theorem2")
        lt = check_l2(r, cert, "tight")
        out.update({"gamma_theorem2": cert.gamma_theorem2, "gamma_tight": cert.gamma_tight,
                    "gamma_linear": cert.gamma_linear, "l2_min_slack": l2.min_slack,
                    "l2_min_slack_time": l2.at_time, "l2_min_slack_tight": lt.min_slack,
                    "l2_max_budget_used": l2.max_budget_used,
                    "l2_max_budget_used_tight": lt.max_budget_used})
    if args.out:
        r.save(args.out)
        out["file"] = args.out
    rows = [(k, f"{v:.6g}" if isinstance(v, float) else v) for k, v in out.items()]
    emit(out, args.json, rows)
    return 0 if r.ok else 3


def add_subcommands(sub, pd_type):
    p = sub.add_parser("simulate", help="simulate the nonlinear loop with the real camera")
    p.add_argument("--gains", help="gain-set file")
    p.add_argument("--kc", help="K_c SPEC (one number or six)")
    p.add_argument("--ke", help="K_e SPEC (one number or six)")
    p.add_argument("--pd", nargs=3, type=pd_type, metavar=("X", "Y", "Z"))
    p.add_argument("--scenario", choices=("paper", "worst-case", "sinusoid", "static"), default="paper")
    p.add_argument("--trajectory", help="CSV of t,x,y,z,rx,ry,rz or t,x,y,z,qw,qx,qy,qz")
    p.add_argument("--frame-rate", type=pd_type, help="camera frame rate [Hz] (sampled-data mode)")
    p.add_argument("--noise", type=pd_type, help="pixel noise sigma [px] (needs --frame-rate)")
    p.add_argument("--duration", type=pd_type, help="seconds (default 8)")
    p.add_argument("--eps", type=pd_type, default=0.02, help="worst-case twist size (default 0.02)")
    p.add_argument("--focal-length", type=pd_type, default=800.0, help="lambda [px] (default 800)")
    p.add_argument("--image-size", nargs=2, type=pd_type, metavar=("W", "H"),
                   help="finite image [px]: a feature leaving it stops the run")
    p.add_argument("--step", type=pd_type, default=2e-3, help="integration step [s]")
    p.add_argument("--out", help="save the run (FILE.npz + FILE.json)")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_simulate)
