"""Wheel forces from the stress distributions, batched over states.

W, DP and T follow seed 002 eqs 10-12; seed 001's split (eqs 13-16) is returned too:
traction F = r b int tau cos, motion resistance R_t = -r b int sigma sin (so that the
longitudinal resultant F + R_t is the drawbar pull; seed 001's text says r_t is negative
on (0, theta_1), which fixes this sign), resistance moment M_omega = -r^2 b int tau = -T.

Quadrature: Gauss-Legendre on each smooth segment of the contact ([theta_r, theta_m] and
[theta_m, theta_f] for Wong-Reece; [-theta_2, 0] and [0, theta_f] for seed 001's geometry),
with the substitution theta = end - (end - start) t^2 at the ends where sigma ~ (distance)^n,
which removes the endpoint singularity of the derivative for n < 1. In skid the segment holding the
angle where the shear displacement changes sign (tau reverses) is split there (see _shear_reversal);
depths use sin theta_f sin d - cos theta_f (1 - cos d), d = theta_f - theta, which keeps full relative
precision at small entry angles. The reference adaptive quadrature lives in the tests
(test/reference_quadrature.py); the agreement is tested there and reported in docs/core_model.md.
"""

from __future__ import annotations

import functools
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, fields

import numpy as np

from .kinematics import speed_ratio
from .params import ModelOptions, Soil, Wheel
from .pressure_sinkage import pressure_coefficient
from .stress import MAX_SPEED_RATIO, max_stress_angle

_CHUNK = 4096  # states per block: the (block x nodes) temporaries stay in L2 cache
_N_CPU = min(os.cpu_count() or 1, 4)


@dataclass(frozen=True)
class WheelForces:
    """Forces on one or many wheels (arrays of the broadcast state shape). SI units.

    load               W: vertical force the soil carries (N), seed 002 eq 10 / seed 001 eq 13
    drawbar_pull       DP: net longitudinal force, + forward (N), seed 002 eq 12
    torque             T: soil resistance torque about the axle (N m), seed 002 eq 11
    traction           F (N), seed 001 eq 14
    motion_resistance  R_t (N, negative = resisting), seed 001 eq 15 (sign: see module doc)
    resistance_moment  M_omega = -T (N m), seed 001 eq 16
    theta_f, theta_r, theta_m  entry, rear (<= 0) and maximum-stress angles (rad)
    sinkage            z0 = r (1 - cos theta_f) (m)
    """

    load: np.ndarray
    drawbar_pull: np.ndarray
    torque: np.ndarray
    traction: np.ndarray
    motion_resistance: np.ndarray
    resistance_moment: np.ndarray
    theta_f: np.ndarray
    theta_r: np.ndarray
    theta_m: np.ndarray
    sinkage: np.ndarray

    def __getitem__(self, index: object) -> WheelForces:
        return WheelForces(**{f.name: getattr(self, f.name)[index] for f in fields(self)})

    def as_dict(self) -> dict[str, np.ndarray]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@functools.lru_cache(maxsize=32)
def _nodes(m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Gauss-Legendre on t in [0, 1]: nodes t, weights w; plus the t^2 map (s = t^2, ds = 2t dt).

    Cached (leggauss solves an eigenproblem: ~0.1 ms, more than a scalar force evaluation); read-only.
    """
    x, w = np.polynomial.legendre.leggauss(m)
    t = 0.5 * (x + 1.0)
    wt = 0.5 * w
    out = (t, wt, t * t, 2.0 * t * wt)
    for a in out:
        a.setflags(write=False)
    return out


def flat_broadcast(value: object, size: int) -> np.ndarray:
    """A scalar or per-state parameter as a flat array of ``size`` states (a view where possible)."""
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (size,):
        return value  # already flat (the per-sample callers): no conversions
    arr = np.asarray(value, dtype=float)
    return np.broadcast_to(arr.reshape(-1) if arr.size == size else arr, (size,)) if arr.ndim else \
        np.full(size, float(arr))


def _shear_reversal(tf: np.ndarray, tr: np.ndarray, q: np.ndarray, max_iter: int = 60) -> np.ndarray:
    """Split angle for skidding states: where the shear displacement j changes sign; NaN: no split.

    j = r g(theta), g = (theta_f - theta) - q (sin theta_f - sin theta), q = v/(r w) (seed 002 eq 4).
    In skid (q > 1) with q cos theta_f < 1, j > 0 just behind the entry and g increases with theta
    on [-theta*, theta*], theta* = arccos(1/q) (g' = q cos theta - 1), so at most one zero theta_0 lies
    in [lo, theta*], lo = max(theta_r, -theta*); there tau ~ sign(j) reverses, a kink the quadrature
    must not straddle. Without a zero there (g(lo) >= 0) the split is at lo (none if lo = theta_r), so
    that the composite rule, hence W(theta_f), stays continuous when the zero appears or disappears
    (the equilibrium solver needs that): theta_0 -> theta_f, theta_0 -> theta_r and theta_0 -> lo all
    merge with a neighbouring rule. Safeguarded Newton from the quadratic model of g about its maximum
    theta*, converged to 1e-12 rad (so that theta_0, hence W, is continuous to round-off).
    """
    out = np.full(tf.shape, np.nan)
    cand = np.flatnonzero((q > 1.0) & (q * np.cos(tf) < 1.0))
    if cand.size == 0:
        return out
    f, qq = tf[cand], q[cand]
    sin_f = np.sin(f)
    hi = np.arccos(1.0 / qq)
    lo = np.maximum(tr[cand], -hi)
    g_lo = (f - lo) - qq * (sin_f - np.sin(lo))
    has = g_lo < 0.0
    # no zero: split at lo, unless lo = theta_r (that split would be the unsplit rule anyway)
    out[cand] = np.where(lo > tr[cand], lo, np.nan)
    if not np.any(has):
        return out
    cand, f, qq, sin_f, lo, hi = cand[has], f[has], qq[has], sin_f[has], lo[has], hi[has]
    # start: g(theta) ~ g(theta*) - q sin(theta*) (theta - theta*)^2 / 2
    g_hi = np.maximum((f - hi) - qq * (sin_f - np.sin(hi)), 0.0)
    x = np.maximum(hi - np.sqrt(2.0 * g_hi / (qq * np.sin(hi))), lo)
    act = np.arange(cand.size)
    for it in range(max_iter):
        xa, qa, lo_a, hi_a = x[act], qq[act], lo[act], hi[act]
        g = (f[act] - xa) - qa * (sin_f[act] - np.sin(xa))
        neg = g < 0.0
        lo_a = np.where(neg, xa, lo_a)
        hi_a = np.where(neg, hi_a, xa)
        dg = qa * np.cos(xa) - 1.0
        with np.errstate(divide="ignore", invalid="ignore"):
            x_new = xa - g / dg
        x_new = np.where((x_new >= lo_a) & (x_new <= hi_a), x_new, 0.5 * (lo_a + hi_a))
        x[act], lo[act], hi[act] = x_new, lo_a, hi_a
        if it >= 3:  # most states converge in 4 steps; carry on with the others only
            act = act[(np.abs(x_new - xa) > 1e-12) & (g != 0.0)]
            if act.size == 0:
                break
    out[cand] = x
    return out


def _pieces(specs: list[tuple[np.ndarray, np.ndarray, str]], nodes: tuple[np.ndarray, ...],
            m: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of consecutive rules ``specs`` (a, b, kind) on [a, b] (columns (N, 1)), side by
    side in one (N, m * len(specs)) array each: "plain" Gauss, or the t^2 map clustered at the "start"
    (a) or the "end" (b), where sigma ~ (distance)^n."""
    t, wt, s2, w2 = nodes
    rows = specs[0][0].shape[0]
    theta = np.empty((rows, m * len(specs)))
    weight = np.empty((rows, m * len(specs)))
    for k, (a, b, kind) in enumerate(specs):
        th, w = theta[:, k * m:(k + 1) * m], weight[:, k * m:(k + 1) * m]
        span = b - a
        np.multiply(span, t[None, :] if kind == "plain" else s2[None, :], out=th)
        if kind == "end":
            np.subtract(b, th, out=th)  # b - (b - a) s2
        else:
            np.add(a, th, out=th)  # a + (b - a) t
        np.multiply(span, wt[None, :] if kind == "plain" else w2[None, :], out=w)
    return theta, weight


def _sin_half(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sin d, 1 - cos d) from one sine: s = sin(d/2), 1 - cos d = 2 s^2, sin d = 2 s sqrt(1 - s^2)
    (0 <= d <= pi here, so cos(d/2) >= 0; full precision unless d is within ~1e-4 of pi, which only
    the rear end of a contact with theta_f ~ pi/2 and rear ratio ~ 1 reaches, where sigma ~ 0).
    New arrays."""
    s = np.multiply(d, 0.5)
    np.sin(s, out=s)
    s2 = np.square(s)
    sin_d = np.subtract(1.0, s2)
    np.sqrt(sin_d, out=sin_d)
    sin_d *= s
    sin_d *= 2.0
    s2 *= 2.0
    return sin_d, s2


def _sums(theta: np.ndarray, weight: np.ndarray, n_rear: int, tf2: np.ndarray, tr: np.ndarray,
          tm: np.ndarray, q: np.ndarray, par: dict[str, np.ndarray], options: ModelOptions,
          want_all: bool, mirror: bool = False) -> dict[str, np.ndarray]:
    """Integrate the stresses at nodes ``theta`` (N, P); the first ``n_rear`` columns lie behind theta_m.

    Angles are handled as d = theta_f - theta (>= 0): cos/sin theta by rotation from theta_f, and the
    depth cos theta - cos theta_f = sin theta_f sin d - cos theta_f (1 - cos d), free of the
    cancellation of the plain difference at small entry angles (which left W(theta_f) noisy at 1e-9
    relative for light loads and stalled the equilibrium solver).
    ``mirror``: Wong-Reece with the rear rule on [theta_r, theta_m] and the front rule on
    [theta_m, theta_f] (same t^2 nodes): the rear's mapped angles (seed 002 eq 8) are then exactly the
    front nodes, so the rear normal stresses are the front ones.
    Written with in-place operations (the arrays are the hot path of every batched call).
    """
    r = par["radius"][:, None]
    mu = par.get("mu_s")
    cos_f = np.cos(tf2)
    sin_f = np.sin(tf2)
    d = np.subtract(tf2, theta)
    sin_d, omc = _sin_half(d)  # sin d, 1 - cos d
    s_sd = sin_f * sin_d  # sin theta_f sin d
    sin_d *= cos_f  # -> cos theta_f sin d
    c_sd = sin_d
    cf_omc = cos_f * omc
    omc *= sin_f  # -> sin theta_f (1 - cos d)
    sf_omc = omc
    # cos theta = cos theta_f (1 - (1 - cos d)) + sin theta_f sin d; sin theta likewise
    cos_t = np.subtract(cos_f, cf_omc)
    cos_t += s_sd
    sin_t = np.subtract(sin_f, sf_omc)
    sin_t -= c_sd
    # depth / r = cos theta - cos theta_f: seed 001 eqs 9-10 (z = z0 - r (1 - cos theta)), seed 002 eq 7
    depth = np.subtract(s_sd, cf_omc, out=s_sd)
    k_rn = (par["k_eff"] * par["radius"] ** par["n"])[:, None]
    n = par["n"][:, None]
    if mirror:
        front = depth[:, n_rear:]
        np.maximum(front, 0.0, out=front)
        np.power(front, n, out=front)
        front *= k_rn
        depth[:, :n_rear] = front
        sigma = depth
    else:
        if options.geometry != "seed001" and n_rear:
            # seed 002 eq 8 (rear): the mapped angle theta_f - d_m,
            # d_m = (theta - theta_r) / (theta_m - theta_r) (theta_f - theta_m)
            span = np.maximum(tm - tr, 1e-300)
            d_m = np.subtract(theta[:, :n_rear], tr)
            d_m *= (tf2 - tm) / span
            sin_m, omc_m = _sin_half(d_m)
            sin_m *= sin_f
            omc_m *= cos_f
            depth[:, :n_rear] = sin_m - omc_m
        np.maximum(depth, 0.0, out=depth)
        # sigma = k (r depth)^n (seed 001 eq 10 / seed 002 eqs 7-8)
        sigma = np.power(depth, n, out=depth)
        sigma *= k_rn
    # shear displacement j / r = d - q (sin theta_f - sin theta), seed 002 eq 4 / seed 001 eq 8
    # (stress.shear_displacement); sin theta_f - sin theta = sin theta_f (1 - cos d) + cos theta_f sin d
    j_r = np.add(sf_omc, c_sd, out=sf_omc)
    j_r *= -q
    j_r += d
    # shear strength, stress.shear_strength: c + sigma tan phi (seed 002 eq 9), or the modified
    # criterion min(mu_s sigma, c + sigma tan phi) (seed 001 eq 11)
    tmax = np.multiply(sigma, par["tan_phi"][:, None], out=d)
    tmax += par["c"][:, None]
    if options.shear_criterion == "modified" and mu is not None:
        np.minimum(tmax, sigma * mu[:, None], out=tmax)
    # Janosi-Hanamoto, stress.shear_stress: tau = tau_max (1 - exp(-|j| / K)) sign(j)
    # (seed 002 eq 9, seed 001 eq 12)
    tau = np.abs(j_r, out=c_sd)
    tau *= (-r / par["K"][:, None])
    np.expm1(tau, out=tau)
    tau *= tmax
    np.copysign(tau, j_r, out=tau)
    sigma *= weight
    tau *= weight
    rb = par["radius"] * par["width"]
    load = np.einsum("ij,ij->i", sigma, cos_t)
    load += np.einsum("ij,ij->i", tau, sin_t)
    load *= rb
    if not want_all:
        return {"load": load, "theta_m": tm[:, 0]}
    t_cos = np.einsum("ij,ij->i", tau, cos_t)
    s_sin = np.einsum("ij,ij->i", sigma, sin_t)
    t_int = tau @ np.ones(tau.shape[1])
    return {
        "load": load,
        "traction": rb * t_cos,
        "motion_resistance": -rb * s_sin,
        "drawbar_pull": rb * (t_cos - s_sin),
        "torque": rb * par["radius"] * t_int,
        "theta_m": tm[:, 0],
    }


def _evaluate(tf: np.ndarray, slip: np.ndarray, par: dict[str, np.ndarray], options: ModelOptions,
              want_all: bool) -> dict[str, np.ndarray]:
    """Integrate the stresses for flat arrays (length N). Returns sums for W, DP, T, F, R_t.

    Segments: [theta_r, theta_m] and [theta_m, theta_f] (theta_m = 0 for seed 001's geometry); in
    skid, the segment holding the shear reversal angle theta_0 (see :func:`_shear_reversal`) is
    split there, so that no Gauss rule straddles the sign change of tau.
    """
    nodes = _nodes(int(options.n_nodes))
    m = int(options.n_nodes)
    tf2 = tf[:, None]
    sl = slip[:, None]
    tr = (-options.rear_angle_ratio * tf)[:, None]
    if options.geometry == "seed001":
        tm = np.zeros_like(tf2)
        # rear [theta_r, 0]: sigma finite at theta_r -> plain Gauss; front [0, theta_f]: t^2 map at theta_f
        rear_kind = "plain"
    else:
        tm = max_stress_angle(tf2, sl, options)
        # rear [theta_r, theta_m]: t^2 map at theta_r (sigma -> 0 there)
        rear_kind = "start"
    # seed 001's rear segment [-theta_2, 0] is empty without rear contact: no nodes for it
    skip_rear = options.geometry == "seed001" and options.rear_angle_ratio == 0.0
    q = np.minimum(speed_ratio(sl), MAX_SPEED_RATIO)
    th0 = _shear_reversal(tf, tr[:, 0], q[:, 0])
    split = np.isfinite(th0)

    def group(rows: np.ndarray | slice, where: str) -> dict[str, np.ndarray]:
        a_tr, a_tm, a_tf = tr[rows], tm[rows], tf2[rows]
        pieces: list[tuple[np.ndarray, np.ndarray, str]] = []  # (a, b, kind) of each rule, rear first
        if where == "rear":
            t0 = th0[rows][:, None]
            # both pieces keep the rear rule's kind, so that theta_0 -> theta_r gives the unsplit rule
            pieces += [(a_tr, t0, rear_kind), (t0, a_tm, rear_kind)]
        elif not skip_rear:
            pieces.append((a_tr, a_tm, rear_kind))
        n_rear = m * len(pieces)
        if where == "front":
            t0 = th0[rows][:, None]
            # both pieces mapped at their front end, so that theta_0 -> theta_f gives the unsplit rule
            pieces += [(a_tm, t0, "end"), (t0, a_tf, "end")]
        else:
            # front [theta_m, theta_f]: t^2 map at theta_f (sigma ~ (theta_f - theta)^n there)
            pieces.append((a_tm, a_tf, "end"))
        theta, weight = _pieces(pieces, nodes, m)
        sub = par if isinstance(rows, slice) else {k: v[rows] for k, v in par.items()}
        mirror = where == "none" and rear_kind == "start"
        return _sums(theta, weight, n_rear, a_tf, a_tr, a_tm, q[rows], sub, options, want_all, mirror)

    if not np.any(split):
        return group(slice(None), "none")
    out: dict[str, np.ndarray] | None = None
    in_rear = split & (th0 < tm[:, 0])
    for mask, where in ((~split, "none"), (in_rear, "rear"), (split & ~in_rear, "front")):
        rows = np.flatnonzero(mask)
        if rows.size == 0:
            continue
        res = group(rows, where)
        if out is None:
            out = {k: np.empty(tf.size) for k in res}
        for k, v in res.items():
            out[k][rows] = v
    assert out is not None
    return out


def _parameters(soil: Soil, wheel: Wheel, options: ModelOptions, size: int) -> dict[str, np.ndarray]:
    k_eff, n = pressure_coefficient(soil, wheel.width, options.pressure_sinkage)
    par = {
        "radius": flat_broadcast(wheel.radius, size),
        "width": flat_broadcast(wheel.width, size),
        "k_eff": flat_broadcast(k_eff, size),
        "n": flat_broadcast(n, size),
        "c": flat_broadcast(soil.c, size),
        "tan_phi": flat_broadcast(np.tan(soil.phi), size),
        "K": flat_broadcast(soil.K, size),
    }
    if options.shear_criterion == "modified" and soil.mu_s is not None:
        par["mu_s"] = flat_broadcast(soil.mu_s, size)
    return par


def _run_chunked(fn, size: int, threads: int | None) -> list[dict[str, np.ndarray]]:
    bounds = [(i, min(i + _CHUNK, size)) for i in range(0, size, _CHUNK)]
    n_threads = threads if threads is not None else _N_CPU
    if len(bounds) > 1 and n_threads > 1:
        with ThreadPoolExecutor(max_workers=n_threads) as pool:
            return list(pool.map(lambda ab: fn(*ab), bounds))
    return [fn(a, b) for a, b in bounds]


def parameters_of(soil: Soil, wheel: Wheel, options: ModelOptions, size: int) -> dict[str, np.ndarray]:
    """The per-state soil and wheel parameters :func:`batch_integrals` uses for ``size`` states (read-only):
    callers that integrate the same soil and wheel for many calls of one size compute them once."""
    par = _parameters(soil, wheel, options, size)
    for v in par.values():
        v.setflags(write=False)
    return par


def batch_integrals(theta_f: np.ndarray, slip: np.ndarray, soil: Soil, wheel: Wheel,
                    options: ModelOptions, *, want_all: bool = True,
                    threads: int | None = None, parameters: dict[str, np.ndarray] | None = None
                    ) -> dict[str, np.ndarray]:
    """Flat-array core of :func:`wheel_forces` (also used by the equilibrium solver).

    ``parameters``: :func:`parameters_of` for this soil, wheel, options and size (else computed here)."""
    tf = np.ascontiguousarray(theta_f, dtype=float).reshape(-1)
    size = tf.size
    sl = flat_broadcast(slip, size)
    par = _parameters(soil, wheel, options, size) if parameters is None else parameters
    if 0 < size <= _CHUNK:  # one block: no slicing, no concatenation
        return _evaluate(tf, sl, par, options, want_all)

    def work(a: int, b: int) -> dict[str, np.ndarray]:
        return _evaluate(tf[a:b], sl[a:b], {k: v[a:b] for k, v in par.items()}, options, want_all)

    parts = _run_chunked(work, size, threads)
    if not parts:
        keys = ("load", "theta_m") if not want_all else (
            "load", "traction", "motion_resistance", "drawbar_pull", "torque", "theta_m")
        return {k: np.zeros(0) for k in keys}
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def wheel_forces(theta_f: np.ndarray | float, slip: np.ndarray | float, soil: Soil, wheel: Wheel,
                 options: ModelOptions | None = None, *, threads: int | None = None) -> WheelForces:
    """Forces for entry angles ``theta_f`` [rad] and signed slips ``slip`` (broadcast together,
    and with any array-valued soil/wheel field). Vectorised; scalars give 0-d arrays.

    Raises ValueError naming the value for an entry angle outside [0, pi/2] or a slip outside [-1, 1).
    """
    options = options or ModelOptions()
    shape = np.broadcast_shapes(np.shape(theta_f), np.shape(slip), *(np.shape(v) for v in (
        soil.n, soil.k_c, soil.k_phi, soil.c, soil.phi, soil.K, wheel.radius, wheel.width)))
    tf = np.broadcast_to(np.asarray(theta_f, dtype=float), shape)
    sl = np.broadcast_to(np.asarray(slip, dtype=float), shape)
    _validate_state(tf, sl)
    out = batch_integrals(tf, sl, soil, wheel, options, threads=threads)
    r = np.broadcast_to(np.asarray(wheel.radius, dtype=float), shape)
    return WheelForces(
        load=out["load"].reshape(shape),
        drawbar_pull=out["drawbar_pull"].reshape(shape),
        torque=out["torque"].reshape(shape),
        traction=out["traction"].reshape(shape),
        motion_resistance=out["motion_resistance"].reshape(shape),
        resistance_moment=-out["torque"].reshape(shape),
        theta_f=np.array(tf),
        theta_r=-options.rear_angle_ratio * np.array(tf),
        theta_m=out["theta_m"].reshape(shape),
        sinkage=r * (1.0 - np.cos(tf)),
    )


def _validate_state(theta_f: np.ndarray, slip: np.ndarray) -> None:
    bad = ~np.isfinite(theta_f) | (theta_f < 0.0) | (theta_f > np.pi / 2 + 1e-12)
    if np.any(bad):
        raise ValueError(f"entry angle theta_f must lie in [0, pi/2] rad, got {float(theta_f[bad].flat[0])!r}")
    bad = ~np.isfinite(slip) | (slip < -1.0) | (slip >= 1.0)
    if np.any(bad):
        raise ValueError(f"slip must lie in [-1, 1), got {float(slip[bad].flat[0])!r}")

