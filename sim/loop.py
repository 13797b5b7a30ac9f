"""The nonlinear visual feedback loop on SE(3), batched over a leading axis.

State: camera pose ``(p_wc, R_wc)`` and observer state ``(p_bar, R_bar)``; the
target comes from a scenario.  The controller sees only the image and its own
estimate: ``e_e`` from (32), ``u`` from (46).  The true errors are recorded
beside the measured ones.

Continuous mode integrates with RKMK4 (Runge-Kutta-Munthe-Kaas, classical RK4
in the Lie algebra with the exact ``dexp^-1``) for both rotations and RK4 for
the vectors and the running integrals, split at the scenario's breakpoints, so
rotations stay on SO(3) to rounding.  Sampled-data mode takes the image at a
frame rate and holds ``u`` over one frame; the held flows are exact
exponentials.

References
----------
.. [1] The paper, eqs. (5), (21), (32), (33)-(36), (41), (46); docs/theory.rst *The closed loop*.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import os

import numpy as np

from vfcert.errors import InvalidInputError
from vfcert.certify.model import B
from vfcert.validate import as_pose_position, as_positive
from vfcert.camera import check_camera, feature_points_camera, grid_features, measured_estimation_error, project
from vfcert.lie import dexp_inv, e_R, exp, left_jacobian, phi

__all__ = ["LoopConfig", "simulate_arrays", "frame_grid", "estimate_steps", "check_run_size", "bytes_per_step"]


@dataclass(frozen=True)
class LoopConfig:
    """Camera and integration settings.

    Attributes
    ----------
    features : ndarray (n, 3)
        Feature points in the object frame (default: 3x3 grid, pitch 0.1 m).
    focal_length : float
        lambda, in pixels (only matters with noise, a finite image or a calibration error).
    model_focal_length : float or None
        The focal length the observer assumes (None: the true one); differs from
        ``focal_length`` under a calibration error.
    model_features : ndarray (n, 3) or None
        The feature layout the observer assumes (None: the true one).
    step : float
        Integration step [s] (continuous mode); sub-step for the records in sampled mode.
    frame_rate : float or None
        Camera frame rate [Hz]; None for the continuous-time loop of the paper.
    noise_px : float
        Pixel noise standard deviation (sampled mode only).
    image_size : (width, height) in pixels or None (unbounded image).
    cond_max : float
        J is declared rank-deficient above this condition number.
    error_max : float
        ``|e|`` above this is declared divergence.
    delay : int
        Latency in whole frames (sampled mode): the inputs of frame k use the image of
        frame k - delay; before the first image arrives the inputs are zero.
    jitter : float or None
        Largest frame interval h_max [s] (>= 1/frame_rate): frame intervals are drawn
        uniformly from [1/F, h_max] with ``seed``; None for periodic frames.
    seed : int
        Noise seed.
    max_steps : int
        Refuse a run whose batch needs more integration steps than this (the
        estimate comes before anything is allocated); raise it for long runs.
    max_memory : float
        Refuse a run whose batch needs more memory than this many GB (estimated before
        anything is allocated, from the measured cost of a step; default 8).
    compiled : bool
        Run the continuous-time loop in the compiled kernel (:mod:`vfcert.sim.kernel`);
        False runs this module's numpy code, the reference (same numbers to 1e-12).
    """

    features: np.ndarray = field(default_factory=grid_features)
    focal_length: float = 800.0
    model_focal_length: float | None = None
    model_features: np.ndarray | None = None
    step: float = 2e-3
    frame_rate: float | None = None
    noise_px: float = 0.0
    image_size: tuple | None = None
    cond_max: float = 1e6
    error_max: float = 1e3
    delay: int = 0
    jitter: float | None = None
    seed: int = 0
    compiled: bool = True
    max_steps: int = 5_000_000
    max_memory: float = 8.0

    def __post_init__(self):
        f = np.asarray(self.features, dtype=float)
        if f.ndim != 2 or f.shape[1] != 3 or f.shape[0] < 4 or not np.all(np.isfinite(f)):
            raise InvalidInputError(f"features must be a finite (n, 3) array with n >= 4, got {f.shape}")
        focal, size = check_camera(self.focal_length, self.image_size)  # a focal length in metres is refused
        object.__setattr__(self, "focal_length", focal)
        object.__setattr__(self, "image_size", size)
        for name, lo, hi in (("step", 1e-12, 1.0),):
            v = as_positive(getattr(self, name), name)
            if not lo <= v <= hi:
                raise InvalidInputError(f"{name} must be from {lo:g} to {hi:g}, got {v:g}")
            object.__setattr__(self, name, v)
        object.__setattr__(self, "frame_rate", as_positive(self.frame_rate, "frame rate [Hz]", allow_none=True))
        object.__setattr__(self, "jitter", as_positive(self.jitter, "jitter [s]", allow_none=True))
        object.__setattr__(self, "noise_px", float(as_positive(self.noise_px, "noise [px]"))
                           if self.noise_px else 0.0)
        for name in ("cond_max", "error_max"):
            object.__setattr__(self, name, as_positive(getattr(self, name), name))
        object.__setattr__(self, "max_memory", as_positive(self.max_memory, "max_memory [GB]"))
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, (int, np.integer)) or self.max_steps < 1:
            raise InvalidInputError(f"max_steps must be a whole number >= 1, got {self.max_steps!r}")
        if isinstance(self.delay, bool) or not isinstance(self.delay, (int, np.integer)) \
                or not 0 <= self.delay <= 10:
            raise InvalidInputError(f"delay must be a whole number of frames from 0 to 10, got {self.delay!r}")
        if self.model_focal_length is not None:
            object.__setattr__(self, "model_focal_length", check_camera(self.model_focal_length)[0])
        if self.model_features is not None:
            m = np.asarray(self.model_features, dtype=float)
            if m.shape != f.shape or not np.all(np.isfinite(m)):
                raise InvalidInputError(f"model features must be finite with the features' shape {f.shape}, got {m.shape}")
        if self.jitter is not None:
            if self.frame_rate is None:
                raise InvalidInputError("jitter needs a frame rate (the image is sampled)")
            if not (math.isfinite(self.jitter) and self.jitter >= (1 - 1e-12) / self.frame_rate):
                raise InvalidInputError(f"jitter (the largest frame interval) must be >= 1/F = "
                                        f"{1 / self.frame_rate:.6g} s, got {self.jitter!r}")
        if self.delay and self.frame_rate is None:
            raise InvalidInputError("a delay in frames needs a frame rate (the image is sampled)")
        if self.noise_px > 0 and self.frame_rate is None:
            raise InvalidInputError("pixel noise needs a frame rate (the image is sampled)")

    def params(self) -> dict:
        return {"features": np.asarray(self.features).tolist(), "focal_length": self.focal_length,
                "step": self.step, "frame_rate": self.frame_rate, "delay": int(self.delay),
                "jitter": self.jitter,
                "noise_px": self.noise_px, "model_focal_length": self.model_focal_length,
                "model_features": None if self.model_features is None else np.asarray(self.model_features).tolist(),
                "image_size": list(self.image_size) if self.image_size else None,
                "cond_max": self.cond_max, "error_max": self.error_max, "seed": self.seed,
                "integrator": ("RKMK4" if self.frame_rate is None else "held input, exact flows")
                + (" (compiled)" if self.uses_kernel else " (numpy)")}

    @property
    def uses_kernel(self) -> bool:
        """Whether a run goes through :mod:`vfcert.sim.kernel` (else this module's numpy code)."""
        return bool(self.compiled)

    @property
    def observer_features(self) -> np.ndarray:
        return np.asarray(self.features if self.model_features is None else self.model_features, dtype=float)

    @property
    def observer_focal_length(self) -> float:
        return self.focal_length if self.model_focal_length is None else self.model_focal_length


def _bmv(A, x):
    return (A @ x[..., None])[..., 0]


class _Loop:
    """Right-hand side and diagnostics of the closed loop for one batch."""

    def __init__(self, K_c, K_e, p_d, R_d, scenario, cfg):
        self.Kc, self.Ke, self.pd, self.Rd = K_c, K_e, p_d, R_d
        self.KcB = K_c @ np.stack([B(p) for p in p_d])
        self.sc, self.cfg = scenario, cfg
        self.po = np.asarray(cfg.features, dtype=float)
        self.pm = cfg.observer_features
        self.N = K_c.shape[0]
        self.rng = np.random.default_rng(cfg.seed)

    def evaluate(self, t, Rc, pc, Rb, pb, noise=False, full=True, left=False):
        """Inputs and errors at time t; ``full`` adds the records and diagnostics.

        ``left`` takes the scenario's left limit at a breakpoint (the last stage
        of a step that ends on it belongs to the piece before).
        """
        N = self.N
        p_wo, R_wo, V_wo = (np.broadcast_to(a, (N,) + a.shape[1:]) for a in self.sc.state(t, left))
        p = np.einsum("nji,nj->ni", Rc, p_wo - pc)
        R = np.einsum("nji,njk->nik", Rc, R_wo)
        pc_true = feature_points_camera(p, R, self.po)
        f = project(pc_true, self.cfg.focal_length)
        if noise and self.cfg.noise_px > 0:
            f = f + self.rng.normal(scale=self.cfg.noise_px, size=f.shape)
        ee_meas, cond, zbar = measured_estimation_error(f, pb, Rb, self.pm, self.cfg.observer_focal_length,
                                                        with_cond=full)
        Rec = Rb @ np.swapaxes(self.Rd, -1, -2)
        ec = np.concatenate([pb - self.pd, e_R(Rec)], axis=1)
        Ree = np.einsum("nji,njk->nik", Rb, R)
        ee_true = np.concatenate([p - pb, e_R(Ree)], axis=1)
        uc = _bmv(self.KcB, ec)
        R1t_ec = np.concatenate([ec[:, :3], np.einsum("nji,nj->ni", Rb, ec[:, 3:])], axis=1)
        ue = _bmv(self.Ke, ee_meas - R1t_ec)
        if not full:
            return dict(V_wo=V_wo, e_c=ec, e_e=ee_true, u_c=uc, u_e=ue)
        Rer = R @ np.swapaxes(self.Rd, -1, -2)
        er = np.concatenate([p - self.pd, e_R(Rer)], axis=1)
        storage = np.stack([0.5 * np.sum(ec[:, :3] ** 2, 1), phi(Rec),
                            0.5 * np.sum(ee_true[:, :3] ** 2, 1), phi(Ree)], axis=1)
        I3 = np.eye(3)
        orth = np.maximum(np.abs(np.swapaxes(Rc, -1, -2) @ Rc - I3).max((1, 2)),
                          np.abs(np.swapaxes(Rb, -1, -2) @ Rb - I3).max((1, 2)))
        return dict(p_wo=p_wo, V_wo=V_wo, p=p, R=R, f=f, e_c=ec, e_e_meas=ee_meas, e_e=ee_true,
                    e_r=er, u_c=uc, u_e=ue, cond=cond, z_min=pc_true[..., 2].min(1),
                    zbar_min=zbar, storage=storage, orthogonality_error=orth)

    def rates(self, Rc, pb, Rb, ev):
        """Time derivatives: camera (5), observer (21); rotations as spatial rates."""
        uc, ue = ev["u_c"], ev["u_e"]
        vc, wc = uc[:, :3], uc[:, 3:]
        dpc = _bmv(Rc, vc)
        wRc = _bmv(Rc, wc)                       # R_wc' = hat(R_wc w_c) R_wc
        dpb = -vc + np.cross(pb, wc) + ue[:, :3]
        wRb = -wc + _bmv(Rb, ue[:, 3:])          # R_bar' = hat(-w_c + R_bar w_ue) R_bar
        e = np.concatenate([ev["e_c"], ev["e_e"]], axis=1)
        dq = np.stack([np.sum(e ** 2, 1), np.sum(ev["V_wo"] ** 2, 1)], axis=1)
        return dpc, wRc, dpb, wRb, dq

    def problems(self, ev, t):
        """Per item: None, or the reason the run must stop at time t."""
        cfg = self.cfg
        out = [None] * self.N
        e2 = np.sum(ev["e_c"] ** 2, 1) + np.sum(ev["e_e"] ** 2, 1)
        bad = (ev["z_min"] <= 0) | (ev["zbar_min"] <= 0) | ~np.isfinite(ev["cond"]) \
            | (ev["cond"] > cfg.cond_max) | ~np.isfinite(e2) | (e2 > cfg.error_max ** 2)
        outside = _outside_image(ev["f"], cfg.image_size)
        for i in np.flatnonzero(bad | outside):
            if ev["z_min"][i] <= 0:
                k = int(np.argmin(feature_points_camera(ev["p"][i:i + 1], ev["R"][i:i + 1], self.po)[0, :, 2]))
                out[i] = _stop_text("behind", t, k=k)
            elif ev["zbar_min"][i] <= 0:
                out[i] = _stop_text("estimate behind", t)
            elif outside[i]:
                out[i] = _stop_text("image", t, k=_worst_image_feature(ev["f"][i], cfg.image_size))
            elif not np.isfinite(ev["cond"][i]) or ev["cond"][i] > cfg.cond_max:
                out[i] = _stop_text("rank", t, c=ev["cond"][i])
            else:
                out[i] = _stop_text("diverged", t, e=math.sqrt(e2[i]))
        return out


# one wording for every stop, whichever path (numpy or compiled) detected it
_STOP_TEXT = {"behind": "feature {k} behind the camera",
              "estimate behind": "estimated feature behind the camera",
              "image": "feature {k} left the image",
              "rank": "image Jacobian J lost rank (condition number {c:.3g})",
              "diverged": "diverged (|e| = {e:.3g})"}


def _stop_text(kind, t, k=0, c=0.0, e=0.0):
    return f"{_STOP_TEXT[kind].format(k=k + 1, c=c, e=e)} at t = {t:.4f} s"


def _outside_image(f, image_size):
    """Rows of image coordinates f (M, 2n) with a feature outside a (width, height) image."""
    if image_size is None:
        return np.zeros(f.shape[0], dtype=bool)
    return (np.abs(f[:, 0::2]).max(1) > image_size[0] / 2) | (np.abs(f[:, 1::2]).max(1) > image_size[1] / 2)


def _worst_image_feature(f, image_size):
    """Index of the feature furthest outside the image, for one row f (2n,)."""
    return int(np.argmax(np.maximum(np.abs(f[0::2]) / image_size[0], np.abs(f[1::2]) / image_size[1])))


_RECORD = ("e_c", "e_e", "e_e_meas", "e_r", "u_c", "u_e", "V_wo", "storage", "cond", "z_min", "f",
           "orthogonality_error")


def _initial(N, init):
    init = init or {}
    Rc = np.broadcast_to(init.get("R_wc", np.eye(3)), (N, 3, 3)).copy()
    pc = np.broadcast_to(init.get("p_wc", np.zeros(3)), (N, 3)).copy()
    Rb = np.broadcast_to(init.get("R_bar", np.eye(3)), (N, 3, 3)).copy()
    pb = np.broadcast_to(init.get("p_bar", np.array([0, 0, 1.0])), (N, 3)).copy()
    return Rc, pc, Rb, pb


def _time_grid(duration, step, breakpoints):
    """Step grid that lands exactly on every breakpoint (pieces integrated separately)."""
    edges = [0.0] + [b for b in breakpoints if 0 < b < duration] + [duration]
    ts = [np.array([0.0])]
    for a, b in zip(edges[:-1], edges[1:]):
        n = max(1, int(math.ceil((b - a) / step - 1e-9)))
        ts.append(np.linspace(a, b, n + 1)[1:])
    return np.concatenate(ts)


def frame_grid(duration, cfg):
    """Record times of a sampled run and which of them are frames.

    Each frame interval (``1/F``, or drawn uniformly from ``[1/F, h_max]`` with the
    config's seed under jitter) is split into equal sub-steps of at most ``cfg.step``.
    Returns ``(t, is_frame)``.
    """
    h0 = 1.0 / cfg.frame_rate
    if cfg.jitter is None:
        sub = max(1, int(math.ceil(h0 / cfg.step - 1e-9)))
        n_frames = int(math.ceil(duration / h0 - 1e-9))
        t = np.arange(n_frames * sub + 1) * (h0 / sub)
        is_frame = np.zeros(len(t), dtype=bool)
        is_frame[::sub] = True
        return t, is_frame
    rng = np.random.default_rng([cfg.seed, 1])  # its own stream: the noise draws stay as they were
    ts, frames, t0 = [0.0], [True], 0.0
    while t0 < duration - 1e-12:
        h = rng.uniform(h0, cfg.jitter)
        sub = max(1, int(math.ceil(h / cfg.step - 1e-9)))
        ts += list(t0 + h * np.arange(1, sub + 1) / sub)
        frames += [False] * (sub - 1) + [True]
        t0 += h
    return np.array(ts), np.array(frames)


# RK4's stability interval on the negative real axis is 2.785: a step beyond it diverges for
# reasons of the integrator, not of the loop
_RK4_STABLE = 2.5


# measured (``tests/test_sim.py::test_memory_estimate_is_measured``): the peak resident memory of a
# run grows by about 1.47 kB a step with 9 features; the records (N_REC + 2n doubles) are held twice
# (the kernel's array and the result's series) beside the scenario's poses and twists
_KERNEL_BYTES = 300e6  # compiling or loading the kernel, and BLAS's thread buffers on first use


def _base_bytes():
    """This process's resident memory now (measured), plus what the kernel and BLAS may still add."""
    try:
        with open("/proc/self/statm") as fh:
            rss = int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError, AttributeError):
        rss = 300e6
    return max(rss, 300e6) + _KERNEL_BYTES


def bytes_per_step(n_features):
    """Bytes of memory a recorded integration step costs (an upper bound of the measured slope)."""
    from vfcert.sim.kernel import N_REC
    return 16 * (N_REC + 2 * n_features) + 8 * 3 * 18 + 200


def estimate_steps(duration, cfg, breakpoints=()):
    """Integration steps of one run, from the arguments alone (nothing allocated)."""
    if cfg.frame_rate is None:
        return duration / cfg.step + len(breakpoints) + 2
    h0 = 1.0 / cfg.frame_rate
    h_max = h0 if cfg.jitter is None else cfg.jitter
    return (duration / h0 + 2) * max(1, math.ceil(h_max / cfg.step - 1e-9))


def check_run_size(N, duration, cfg, n_features, breakpoints=()):
    """Refuse, with the estimate and the way out, a batch too large for this machine's memory."""
    if not (math.isfinite(duration) and duration > 0):
        raise InvalidInputError(f"duration must be a finite positive number of seconds, got {duration!r}")
    steps = estimate_steps(duration, cfg, breakpoints) * N
    gigabytes = (_base_bytes() + steps * bytes_per_step(n_features)) / 1e9
    if steps >= 1e15:  # printed as digits, a number this large fills the screen
        raise InvalidInputError(f"the run needs about {steps:.3g} integration steps: far above any limit; shorten "
                                "the duration or raise the step")
    if gigabytes > cfg.max_memory:
        raise InvalidInputError(
            f"the run needs about {gigabytes:.3g} GB of memory ({steps:,.0f} integration steps): above the "
            f"limit of {cfg.max_memory:g} GB; shorten the duration, raise the step, or raise the limit "
            "(--max-memory, LoopConfig.max_memory)")
    if steps > cfg.max_steps:
        raise InvalidInputError(
            f"the run needs about {steps:,.0f} integration steps ({gigabytes:.3g} GB): above the limit "
            f"of {cfg.max_steps:,}; shorten the duration, raise the step or the frame rate's sub-step, "
            "or raise the limit (--max-steps, LoopConfig.max_steps)")
    return steps, gigabytes


def simulate_arrays(K_c, K_e, p_d, scenario, cfg, R_d=None, init=None, progress=None,
                    compiled=None, final=None):
    """Run the loop for a batch; returns ``(t, records, integrals, stop)``.

    ``final``, a dict, receives the state at the end (at its stop, for an item that stopped):
    ``R_wc, p_wc, R_bar, p_bar`` with a leading batch axis, the ``init`` of a run that goes on;
    with a camera also the controller's pipeline (``held``, ``queue``, ``n_queued``: the inputs
    being applied and those waiting out the latency), so that a run continued from it goes on
    with the same frames in flight (its first grid point is then not a new frame: the frame at
    that instant was taken at the end of the run before).

    ``records[name]`` has shape (N, T, ...); ``integrals`` (N, T, 2) holds the
    running ``int |e|^2`` and ``int |V_wo|^2``; ``stop[i]`` is ``(index, reason)``
    or None.  Items that stop are frozen; their records after the stop are cut
    by the caller.  The continuous-time loop runs in :mod:`vfcert.sim.kernel` unless
    ``compiled=False`` (this module's numpy code, the reference).
    """
    K_c, K_e = np.asarray(K_c, dtype=float), np.asarray(K_e, dtype=float)
    N = K_c.shape[0]
    p_d = np.broadcast_to(np.asarray(p_d, dtype=float), (N, 3)).copy()
    for p in p_d:
        as_pose_position(p)
    R_d = np.broadcast_to(np.eye(3) if R_d is None else R_d, (N, 3, 3)).copy()
    check_run_size(N, scenario.duration, cfg, np.asarray(cfg.features).shape[0], scenario.breakpoints)
    if cfg.frame_rate is None:
        from vfcert.certify.model import K as K_of
        lam = max(float(np.linalg.eigvalsh(K_of(a, b, p))[-1]) for a, b, p in zip(K_c, K_e, p_d))
        if lam * cfg.step > _RK4_STABLE:
            raise InvalidInputError(
                f"the step {cfg.step:g} s is too coarse for these gains: lambda_max(K) = {lam:.4g} 1/s "
                f"needs step <= {_RK4_STABLE / lam:.3g} s (the integrator's stability limit); "
                "lower --step, or simulate with a camera (--frame-rate)")
    loop = _Loop(K_c, K_e, p_d, R_d, scenario, cfg)
    Rc, pc, Rb, pb = _initial(N, init)
    sampled = cfg.frame_rate is not None
    ctrl = _initial_controller(N, init, cfg) if sampled else None
    if sampled:
        t_grid, is_frame = frame_grid(scenario.duration, cfg)
        if ctrl is not None:  # a continued run: the frame at t = 0 was the last one of the run before
            is_frame = is_frame.copy()
            is_frame[0] = False
    else:
        t_grid = _time_grid(scenario.duration, cfg.step, scenario.breakpoints)
    use_kernel = cfg.uses_kernel if compiled is None else bool(compiled)
    if use_kernel:
        return _simulate_compiled(loop, Rc, pc, Rb, pb, progress, t_grid, is_frame if sampled else None, final,
                                  ctrl)
    q = np.zeros((N, 2))
    T = len(t_grid)
    rec = {}
    integrals = np.zeros((N, T, 2))
    alive = np.ones(N, dtype=bool)
    stop = [None] * N

    def store(k, ev):
        for name in _RECORD:
            v = ev[name]
            if name not in rec:
                rec[name] = np.zeros((N, T) + v.shape[1:])
            rec[name][alive, k] = v[alive]
        integrals[alive, k] = q[alive]

    def check(k, ev, t):
        for i, why in enumerate(loop.problems(ev, t)):
            if why and alive[i]:
                alive[i] = False
                stop[i] = (k, why)

    held = None
    waiting = []  # inputs computed from past frames, oldest first (latency)
    if ctrl is not None:  # the pipeline of the run this one continues (one count for the batch: common frames)
        queue0, n0, held0 = ctrl
        held = (held0[:, 0:6].copy(), held0[:, 6:12].copy(), held0[:, 12:18].copy())
        waiting = [(queue0[:, j, 0:6].copy(), queue0[:, j, 6:12].copy(), queue0[:, j, 12:18].copy())
                   for j in range(int(n0.max()))]
    for k, t in enumerate(t_grid):
        if sampled:
            new_frame = bool(is_frame[k])
            ev = loop.evaluate(t, Rc, pc, Rb, pb, noise=new_frame)
            if new_frame:
                waiting.append((ev["u_c"], ev["u_e"], ev["e_e_meas"]))
                if len(waiting) > cfg.delay:
                    held = waiting.pop(0)  # computed from the image of frame k - delay
                elif held is None:  # no image has reached the controller yet
                    held = tuple(np.zeros_like(a) for a in waiting[0])
            # the controller applies what it holds
            ev["u_c"], ev["u_e"], ev["e_e_meas"] = held
        else:
            ev = loop.evaluate(t, Rc, pc, Rb, pb)
        store(k, ev)
        check(k, ev, t)
        if progress is not None:
            progress(k, T)
        if k == T - 1 or not alive.any():
            break
        h = t_grid[k + 1] - t
        if sampled:
            Rc, pc, Rb, pb, q = _held_step(loop, Rc, pc, Rb, pb, q, ev, h, t, alive)
        else:
            Rc, pc, Rb, pb, q = _rkmk4_step(loop, Rc, pc, Rb, pb, q, ev, h, t, alive)
    if final is not None:
        final.update({"R_wc": Rc.copy(), "p_wc": pc.copy(), "R_bar": Rb.copy(), "p_bar": pb.copy()})
        if sampled:
            d = int(cfg.delay)
            queue = np.zeros((N, d + 1, 18))
            for j, w in enumerate(waiting):
                queue[:, j] = np.concatenate(w, axis=1)
            final.update({"held": (np.zeros((N, 18)) if held is None else np.concatenate(held, axis=1)),
                          "queue": queue, "n_queued": np.full(N, len(waiting), dtype=np.int64)})
    return t_grid[:k + 1], {n: v[:, :k + 1] for n, v in rec.items()}, integrals[:, :k + 1], stop


def _initial_controller(N, init, cfg):
    """``(queue, n_queued, held)`` of a continued run's camera pipeline, or None for a run that starts afresh."""
    if not init or "held" not in init:
        return None
    d = int(cfg.delay)
    try:
        held = np.broadcast_to(np.asarray(init["held"], dtype=float), (N, 18)).copy()
        queue = np.broadcast_to(np.asarray(init["queue"], dtype=float), (N, d + 1, 18)).copy()
        n_q = np.broadcast_to(np.asarray(init["n_queued"], dtype=np.int64), (N,)).copy()
    except (KeyError, ValueError) as exc:
        raise InvalidInputError(f"init: the camera pipeline (held, queue, n_queued) does not fit this camera's "
                                f"latency of {d} frame(s) ({exc})") from None
    if np.any(n_q < 0) or np.any(n_q > d):
        raise InvalidInputError(f"init: n_queued must be 0 to {d} (the latency)")
    return queue, n_q, held


def _freeze(alive, new, old):
    shape = (-1,) + (1,) * (new.ndim - 1)
    return np.where(alive.reshape(shape), new, old)


def _rkmk4_step(loop, Rc, pc, Rb, pb, q, ev1, h, t, alive):
    """One RKMK4 step: RK4 in so(3) with exact dexp^-1 for R_wc and R_bar, RK4 for vectors."""
    stages = [loop.rates(Rc, pb, Rb, ev1)]
    for c in (0.5, 0.5, 1.0):
        dpc, wRc, dpb, wRb, _ = stages[-1]
        # Lie-algebra coordinates of this stage, from the previous stage's (dexp^-1
        # corrected) rates: R = exp(u) R0
        uc, ub = c * h * wRc, c * h * wRb
        Rc_s, Rb_s = exp(uc) @ Rc, exp(ub) @ Rb
        pc_s, pb_s = pc + c * h * dpc, pb + c * h * dpb
        ev = loop.evaluate(t + c * h, Rc_s, pc_s, Rb_s, pb_s, full=False, left=True)
        s = loop.rates(Rc_s, pb_s, Rb_s, ev)
        stages.append((s[0], dexp_inv(uc, s[1]), s[2], dexp_inv(ub, s[3]), s[4]))
    comb = [(stages[0][j] + 2 * stages[1][j] + 2 * stages[2][j] + stages[3][j]) * (h / 6) for j in range(5)]
    Rc_n, Rb_n = exp(comb[1]) @ Rc, exp(comb[3]) @ Rb
    return (_freeze(alive, Rc_n, Rc), _freeze(alive, pc + comb[0], pc), _freeze(alive, Rb_n, Rb),
            _freeze(alive, pb + comb[2], pb), _freeze(alive, q + comb[4], q))


def _held_step(loop, Rc, pc, Rb, pb, q, ev, h, t, alive):
    """Exact flow over h with u held: camera T exp(h xi), observer (21) in closed form."""
    uc, ue = ev["u_c"], ev["u_e"]
    vc, wc = uc[:, :3], uc[:, 3:]
    Rc_n = Rc @ exp(h * wc)
    pc_n = pc + _bmv(Rc, _bmv(left_jacobian(h * wc), h * vc))
    Rb_n = exp(-h * wc) @ Rb @ exp(h * ue[:, 3:])
    pb_n = _bmv(exp(-h * wc), pb) + _bmv(left_jacobian(-h * wc), h * (ue[:, :3] - vc))
    # integrals by the trapezoid rule on the record grid (the true e between frames)
    ev_n = loop.evaluate(t + h, Rc_n, pc_n, Rb_n, pb_n, full=False, left=True)
    e0 = np.concatenate([ev["e_c"], ev["e_e"]], 1)
    e1 = np.concatenate([ev_n["e_c"], ev_n["e_e"]], 1)
    dq = 0.5 * h * np.stack([np.sum(e0 ** 2, 1) + np.sum(e1 ** 2, 1),
                             np.sum(ev["V_wo"] ** 2, 1) + np.sum(ev_n["V_wo"] ** 2, 1)], 1)
    return (_freeze(alive, Rc_n, Rc), _freeze(alive, pc_n, pc), _freeze(alive, Rb_n, Rb),
            _freeze(alive, pb_n, pb), _freeze(alive, q + dq, q))


def _simulate_compiled(loop, Rc, pc, Rb, pb, progress, t, is_frame=None, final=None, ctrl=None):
    """A run of the whole batch in compiled calls (:mod:`vfcert.sim.kernel`).

    Continuous time (``is_frame`` None): RKMK4 on the grid ``t``.  Sampled data: the
    image at the frames, inputs held, exact flows, as the numpy reference does.
    """
    from vfcert.sim.kernel import N_REC, RECORD_SLICES, run_rkmk4, run_sampled
    sc, cfg, N = loop.sc, loop.cfg, loop.N

    def full(a):  # C-contiguous, writable float64: one compiled signature for every call
        return np.array(np.broadcast_to(a, a.shape[:1] + (N,) + a.shape[2:]), dtype=np.float64, order="C")
    S0 = [full(a) for a in sc.states(t, left=False)]
    S1 = [full(a) for a in sc.states(t[1:], left=True)]
    n = loop.po.shape[0]
    T = len(t)
    rec = np.zeros((N, T, N_REC + 2 * n))
    integ = np.zeros((N, T, 2))
    stop_idx = np.full(N, -1, dtype=np.int64)
    code = np.zeros(N, dtype=np.int64)
    c = lambda a: np.array(a, dtype=np.float64, order="C")  # noqa: E731
    state = [c(Rc), c(pc), c(Rb), c(pb), np.zeros((N, 2))]
    fixed = [c(loop.KcB), c(loop.Ke), c(loop.pd), c(loop.Rd), c(loop.po), float(cfg.focal_length),
             c(loop.pm), float(cfg.observer_focal_length), float(cfg.cond_max), float(cfg.error_max)]
    if is_frame is None:
        Sm = [full(a) for a in sc.states(0.5 * (t[:-1] + t[1:]), left=False)]

        def step(k0, k1):
            run_rkmk4(t, k0, k1, *S0, *Sm, *S1, *state, *fixed, rec, integ, stop_idx, code)
    else:
        d = int(cfg.delay)
        frames_total = int(np.count_nonzero(is_frame))
        if cfg.noise_px > 0:  # the numpy path's draws, in its order: one (N, 2n) block a frame
            noise = loop.rng.normal(scale=cfg.noise_px, size=(frames_total, N, 2 * n))
        else:
            noise = np.zeros((1, N, 2 * n))
        if ctrl is None:
            controller = [np.zeros((N, d + 1, 18)), np.zeros(N, dtype=np.int64), np.zeros((N, 18)),
                          np.zeros(N, dtype=np.int64), noise]
        else:  # the pipeline of the run this one continues
            controller = [c(ctrl[0]), np.array(ctrl[1], dtype=np.int64), c(ctrl[2]), np.zeros(N, dtype=np.int64),
                          noise]
        frames = np.ascontiguousarray(is_frame, dtype=np.bool_)

        def step(k0, k1):
            run_sampled(t, frames, d, k0, k1, *S0, *S1, *state, *controller, *fixed, rec, integ,
                        stop_idx, code)
    edges = np.unique(np.linspace(0, T, 41).astype(int))  # 40 calls: a live progress bar
    for k0, k1 in zip(edges[:-1], edges[1:]):
        step(int(k0), int(k1))
        if progress is not None:
            progress(int(k1) - 1, T)
    from vfcert.sim.kernel import STOP_BEHIND, STOP_DIVERGED, STOP_ESTIMATE_BEHIND, STOP_RANK
    kinds = {STOP_BEHIND: "behind", STOP_ESTIMATE_BEHIND: "estimate behind", STOP_RANK: "rank",
             STOP_DIVERGED: "diverged"}
    stop = [None] * N
    for i in range(N):
        # the kernel does not know the image size: the first record outside it ends the run
        outside = np.flatnonzero(_outside_image(rec[i, :, N_REC:], cfg.image_size))
        k_img = int(outside[0]) if outside.size else None
        if stop_idx[i] >= 0 and (k_img is None or stop_idx[i] <= k_img):
            k = int(stop_idx[i])
            r = rec[i, k]
            e = np.concatenate([r[slice(*RECORD_SLICES["e_c"])], r[slice(*RECORD_SLICES["e_e"])]])
            stop[i] = (k, _stop_text(kinds[int(code[i])], t[k], k=int(r[RECORD_SLICES["z_min_feature"][0]]),
                                     c=r[RECORD_SLICES["cond"][0]], e=float(np.sqrt(np.sum(e ** 2)))))
        elif k_img is not None:
            stop[i] = (k_img, _stop_text("image", t[k_img],
                                         k=_worst_image_feature(rec[i, k_img, N_REC:], cfg.image_size)))
    records = {name: rec[:, :, a:b] if b - a > 1 else rec[:, :, a]
               for name, (a, b) in RECORD_SLICES.items() if name in _RECORD}
    records["f"] = rec[:, :, N_REC:]
    if final is not None:  # the kernel advanced the state in place
        final.update({"R_wc": state[0].copy(), "p_wc": state[1].copy(), "R_bar": state[2].copy(),
                      "p_bar": state[3].copy()})
        if is_frame is not None:
            final.update({"held": controller[2].copy(), "queue": controller[0].copy(),
                          "n_queued": controller[1].copy()})
    return t, records, integ, stop
