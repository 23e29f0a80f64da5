"""numba kernels of the Panda environment: kinematics, one env step, PCG64 draws, controller.

The only module of ``ivspec.envs.panda`` that imports numba. Kernels are private, take
arrays and scalars only, and are wrapped by the plain-Python modules (``kinematics``,
``env``, ``batched``, ``controller``), which validate their input. Each has a numpy twin:
``kinematics.forward_kinematics_numpy``, ``env.PandaReachEnv`` (the single env steps in
Python around :func:`_observe`), ``numpy.random.PCG64`` and
``controller.directional_actions_numpy``. No ``fastmath``: the single env and the batched
twin must agree bit for bit.

Joint angles of the env kernels are in degrees (so that whole-degree steps add up
exactly), the kinematics kernels take radians.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numba
import numpy as np

from ivspec.envs.panda.constants import N_ACTIVE, N_JOINTS, PANDA_DH

_N_ROWS = len(PANDA_DH)
_A = np.array([row.a for row in PANDA_DH])
_D = np.array([row.d for row in PANDA_DH])
_CA = np.array([math.cos(row.alpha) for row in PANDA_DH])
_SA = np.array([math.sin(row.alpha) for row in PANDA_DH])
_DEG2RAD = math.pi / 180.0


# --- kinematics -------------------------------------------------------------------------


@numba.njit(cache=True)
def _pose(q, scale):
    """Flange pose of one configuration ``q`` (7,) times ``scale`` (radians per unit).

    Returns ``(px, py, pz, r00, r01, r02, r10, r11, r12, r20, r21, r22)``.
    """
    t0, t1, t2, t3 = q[0] * scale, q[1] * scale, q[2] * scale, q[3] * scale
    t4, t5, t6 = q[4] * scale, q[5] * scale, q[6] * scale
    c = (
        math.cos(t0),
        math.cos(t1),
        math.cos(t2),
        math.cos(t3),
        math.cos(t4),
        math.cos(t5),
        math.cos(t6),
    )
    s = (
        math.sin(t0),
        math.sin(t1),
        math.sin(t2),
        math.sin(t3),
        math.sin(t4),
        math.sin(t5),
        math.sin(t6),
    )
    return _pose_cs(c, s)


@numba.njit(cache=True)
def _pose_cs(c, s):
    """:func:`_pose` from the joint angles' cosines ``c`` (7,) and sines ``s`` (7,)."""
    px = 0.0
    py = 0.0
    pz = 0.0
    r00, r01, r02 = 1.0, 0.0, 0.0
    r10, r11, r12 = 0.0, 1.0, 0.0
    r20, r21, r22 = 0.0, 0.0, 1.0
    for i in range(_N_ROWS):
        ct = 1.0
        st = 0.0
        if i < N_JOINTS:
            ct = c[i]
            st = s[i]
        ca = _CA[i]
        sa = _SA[i]
        # local transform: R_l = [[ct, -st, 0], [st ca, ct ca, -sa], [st sa, ct sa, ca]],
        # t_l = (a, -d sa, d ca); p += R t_l, then R = R R_l.
        tx = _A[i]
        ty = -_D[i] * sa
        tz = _D[i] * ca
        px += r00 * tx + r01 * ty + r02 * tz
        py += r10 * tx + r11 * ty + r12 * tz
        pz += r20 * tx + r21 * ty + r22 * tz
        l10 = st * ca
        l11 = ct * ca
        l20 = st * sa
        l21 = ct * sa
        n00 = r00 * ct + r01 * l10 + r02 * l20
        n01 = -r00 * st + r01 * l11 + r02 * l21
        n02 = -r01 * sa + r02 * ca
        n10 = r10 * ct + r11 * l10 + r12 * l20
        n11 = -r10 * st + r11 * l11 + r12 * l21
        n12 = -r11 * sa + r12 * ca
        n20 = r20 * ct + r21 * l10 + r22 * l20
        n21 = -r20 * st + r21 * l11 + r22 * l21
        n22 = -r21 * sa + r22 * ca
        r00, r01, r02 = n00, n01, n02
        r10, r11, r12 = n10, n11, n12
        r20, r21, r22 = n20, n21, n22
    return px, py, pz, r00, r01, r02, r10, r11, r12, r20, r21, r22


@numba.njit(cache=True)
def _fk_batch(q, pos, rot):
    """Flange poses of ``q`` (n, 7) radians into ``pos`` (n, 3) and ``rot`` (n, 3, 3)."""
    for k in range(q.shape[0]):
        p = _pose(q[k], 1.0)
        pos[k, 0] = p[0]
        pos[k, 1] = p[1]
        pos[k, 2] = p[2]
        rot[k, 0, 0] = p[3]
        rot[k, 0, 1] = p[4]
        rot[k, 0, 2] = p[5]
        rot[k, 1, 0] = p[6]
        rot[k, 1, 1] = p[7]
        rot[k, 1, 2] = p[8]
        rot[k, 2, 0] = p[9]
        rot[k, 2, 1] = p[10]
        rot[k, 2, 2] = p[11]


@numba.njit(cache=True)
def _position_deg(q_deg, out):
    """Flange position of one configuration in degrees into ``out`` (3,)."""
    p = _pose(q_deg, _DEG2RAD)
    out[0] = p[0]
    out[1] = p[1]
    out[2] = p[2]


@numba.njit(cache=True)
def _distance3(p, x, y, z):
    dx = p[0] - x
    dy = p[1] - y
    dz = p[2] - z
    return math.sqrt(dx * dx + dy * dy + dz * dz)


# --- one environment --------------------------------------------------------------------


@numba.njit(cache=True)
def _target_distance(start_deg, target_deg, target_pos):
    """Write the flange position of ``target_deg`` into ``target_pos``; return its distance
    from the flange position of ``start_deg``."""
    p = _pose(start_deg, _DEG2RAD)
    _position_deg(target_deg, target_pos)
    return _distance3(target_pos, p[0], p[1], p[2])


@numba.njit(cache=True)
def _observe(q_deg, target_pos, lo, span, box_lo, box_span, obs):
    """Write the observation of state ``q_deg`` into ``obs`` (9,) float32; return the
    flange's distance to ``target_pos``."""
    return _observe_pose(_pose(q_deg, _DEG2RAD), q_deg, target_pos, lo, span, box_lo, box_span, obs)


@numba.njit(cache=True)
def _trig(q_deg, c, s):
    """Cosines and sines of the joint angles ``q_deg`` (7,) into ``c`` and ``s``."""
    for j in range(N_JOINTS):
        theta = q_deg[j] * _DEG2RAD
        c[j] = math.cos(theta)
        s[j] = math.sin(theta)


@numba.njit(cache=True)
def _observe_pose(p, q_deg, target_pos, lo, span, box_lo, box_span, obs):
    """:func:`_observe` given the flange pose ``p`` of ``q_deg``."""
    for j in range(N_ACTIVE):
        obs[j] = (q_deg[j] - lo[j]) / span[j]
    for k in range(3):
        v = (target_pos[k] - box_lo[k]) / box_span[k]
        obs[N_ACTIVE + k] = min(max(v, 0.0), 1.0)
    dx = p[0] - target_pos[0]
    dy = p[1] - target_pos[1]
    dz = p[2] - target_pos[2]
    return math.sqrt(dx * dx + dy * dy + dz * dz)


# --- PCG64, as numpy.random.PCG64 (XSL-RR 128/64) and Generator.random ------------------

_MASK32 = np.uint64(0xFFFFFFFF)
_MULT_HI = np.uint64(0x2360ED051FC65DA4)
_MULT_LO = np.uint64(0x4385DF649FCCF645)
_U32 = np.uint64(32)
_U11 = np.uint64(11)
_U58 = np.uint64(58)
_U63 = np.uint64(63)
_U64 = np.uint64(64)
_ONE = np.uint64(1)
_ZERO = np.uint64(0)
_INV53 = 1.0 / 9007199254740992.0


@numba.njit(cache=True)
def _mul64(a, b):
    """Full 128-bit product of two uint64 as (hi, lo)."""
    a_lo = a & _MASK32
    a_hi = a >> _U32
    b_lo = b & _MASK32
    b_hi = b >> _U32
    p0 = a_lo * b_lo
    p1 = a_lo * b_hi
    p2 = a_hi * b_lo
    p3 = a_hi * b_hi
    mid = (p0 >> _U32) + (p1 & _MASK32) + (p2 & _MASK32)
    lo = (p0 & _MASK32) | (mid << _U32)
    hi = p3 + (p1 >> _U32) + (p2 >> _U32) + (mid >> _U32)
    return hi, lo


@numba.njit(cache=True)
def _next_double(rng, i):
    """Next double in [0, 1) of stream ``i``; ``rng[i]`` = (state_hi, state_lo, inc_hi, inc_lo)."""
    s_hi = rng[i, 0]
    s_lo = rng[i, 1]
    hi, lo = _mul64(s_lo, _MULT_LO)
    hi = hi + s_lo * _MULT_HI + s_hi * _MULT_LO
    new_lo = lo + rng[i, 3]
    carry = _ONE if new_lo < lo else _ZERO
    new_hi = hi + rng[i, 2] + carry
    rng[i, 0] = new_hi
    rng[i, 1] = new_lo
    x = new_hi ^ new_lo
    r = new_hi >> _U58
    out = (x >> r) | (x << ((_U64 - r) & _U63))
    return np.float64(out >> _U11) * _INV53


@numba.njit(cache=True)
def _draw_doubles(rng, i, out):
    """Fill ``out`` with the next doubles of stream ``i`` (the test twin of Generator.random)."""
    for k in range(out.shape[0]):
        out[k] = _next_double(rng, i)


# --- the batched twin -------------------------------------------------------------------

#: The batched twin's settings: ``geom`` (4, 7) rows lo, hi, span, start (degrees); ``box``
#: (2, 3) rows low, span of the workspace box (m); then scalars.
Config = namedtuple(
    "Config",
    "geom box step_deg tolerance max_steps max_tries random_start terminate_on_limit",
)
#: Per-env state: angles q, their cosines cq and sines sq (n, 7), target configuration tq
#: (n, 7), target position tpos (n, 3), steps (n,), PCG64 streams rng (n, 4) uint64.
State = namedtuple("State", "q cq sq tq tpos steps rng")
#: Per-env results of one step: obs, final_obs (n, 9) float32, reward (n,) float32,
#: terminated, truncated, violation, success (n,) bool, distance (n,), lengths (n,) int64.
Outputs = namedtuple(
    "Outputs", "obs final_obs reward terminated truncated violation distance success lengths"
)


@numba.njit(cache=True)
def _reset_one(i, st, cfg):
    """Reset env ``i``, drawing in the single env's order: start joints, then targets."""
    lo = cfg.geom[0]
    span = cfg.geom[2]
    start = cfg.geom[3]
    q = st.q[i]
    tq = st.tq[i]
    for j in range(N_JOINTS):
        q[j] = start[j]
        tq[j] = start[j]
    if cfg.random_start:
        for j in range(N_ACTIVE):
            q[j] = lo[j] + span[j] * _next_double(st.rng, i)
    for _ in range(cfg.max_tries):
        for j in range(N_ACTIVE):
            tq[j] = lo[j] + span[j] * _next_double(st.rng, i)
        if _target_distance(q, tq, st.tpos[i]) > cfg.tolerance:
            break
    _trig(q, st.cq[i], st.sq[i])
    st.steps[i] = 0


@numba.njit(cache=True)
def _step_block(actions, st, cfg, out, start, stop):
    """Step envs ``start .. stop-1`` as ``PandaReachEnv.step`` does; auto-reset those that end.

    The named tuples are unpacked once, outside the loop (field access per env is slow)."""
    q, cq, sq, tpos, steps = st.q, st.cq, st.sq, st.tpos, st.steps
    lo, hi, span = cfg.geom[0], cfg.geom[1], cfg.geom[2]
    box_lo, box_span = cfg.box[0], cfg.box[1]
    step_deg, tolerance, max_steps = cfg.step_deg, cfg.tolerance, cfg.max_steps
    terminate_on_limit = cfg.terminate_on_limit
    obs, final_obs, reward, distance = out.obs, out.final_obs, out.reward, out.distance
    terminated, truncated, violation = out.terminated, out.truncated, out.violation
    success, lengths = out.success, out.lengths
    for i in range(start, stop):
        a = actions[i]
        j = a // 2
        delta = step_deg if a % 2 == 0 else -step_deg
        new = q[i, j] + delta
        violated = False
        if new > hi[j]:
            new = hi[j]
            violated = True
        elif new < lo[j]:
            new = lo[j]
            violated = True
        q[i, j] = new
        theta = new * _DEG2RAD
        cq[i, j] = math.cos(theta)
        sq[i, j] = math.sin(theta)
        steps[i] += 1
        pose = _pose_cs(cq[i], sq[i])
        d = _observe_pose(pose, q[i], tpos[i], lo, span, box_lo, box_span, final_obs[i])
        ok = d <= tolerance
        term = ok or (terminate_on_limit and violated)
        trunc = (not term) and steps[i] >= max_steps
        r = 0.0
        if ok:
            r = 1.0
        elif term or trunc:
            r = -1.0
        reward[i] = r
        terminated[i] = term
        truncated[i] = trunc
        violation[i] = violated
        distance[i] = d
        success[i] = ok
        lengths[i] = steps[i]
        if term or trunc:
            _reset_one(i, st, cfg)
            _observe(q[i], tpos[i], lo, span, box_lo, box_span, obs[i])
        else:
            for k in range(obs.shape[1]):
                obs[i, k] = final_obs[i, k]


@numba.njit(cache=True)
def _step_serial(actions, st, cfg, out):
    _step_block(actions, st, cfg, out, 0, actions.shape[0])


@numba.njit(cache=True, parallel=True)
def _step_parallel(actions, st, cfg, out, blocks):
    """:func:`_step_serial` split into ``blocks`` contiguous blocks over numba's threads."""
    n = actions.shape[0]
    size = (n + blocks - 1) // blocks
    for b in numba.prange(blocks):
        _step_block(actions, st, cfg, out, b * size, min(n, (b + 1) * size))


def _threads() -> int:
    """numba's thread count (for the caller of :func:`_step_parallel`)."""
    return numba.get_num_threads()


@numba.njit(cache=True)
def _reset_all(st, cfg, obs):
    for i in range(st.q.shape[0]):
        _reset_one(i, st, cfg)
        _observe(st.q[i], st.tpos[i], cfg.geom[0], cfg.geom[2], cfg.box[0], cfg.box[1], obs[i])


# --- the directional controller ---------------------------------------------------------


@numba.njit(cache=True)
def _directional(q, tq, out):
    """For each row: the action turning the active joint with the largest |tq - q| towards
    tq (first joint on ties; a zero error counts as positive)."""
    for i in range(q.shape[0]):
        best = 0
        best_err = -1.0
        sign = 1.0
        for j in range(N_ACTIVE):
            e = tq[i, j] - q[i, j]
            ae = abs(e)
            if ae > best_err:
                best_err = ae
                best = j
                sign = e
        out[i] = 2 * best if sign >= 0.0 else 2 * best + 1


# --- inverse kinematics -----------------------------------------------------------------


@numba.njit(cache=True)
def _dls_ik(target, seed_deg, home_deg, pull, lo, hi, iterations, q_out):
    """Damped least squares from ``seed_deg`` (7,) towards ``target`` (3,), with a null-space
    pull of gain ``pull`` towards ``home_deg`` (7,); active joints clipped to ``lo``/``hi``
    after every step. Writes the angles (degrees) into ``q_out`` (7,); returns the
    remaining distance."""
    h = 1e-3  # radians, finite-difference step of the Jacobian
    damping2 = 0.02 * 0.02
    q = seed_deg.copy()
    jac = np.empty((3, N_ACTIVE))
    gram = np.empty((3, 3))
    for _ in range(iterations):
        p = _pose(q, _DEG2RAD)
        for j in range(N_ACTIVE):
            q[j] += h / _DEG2RAD
            pj = _pose(q, _DEG2RAD)
            q[j] -= h / _DEG2RAD
            for r in range(3):
                jac[r, j] = (pj[r] - p[r]) / h
        for r in range(3):
            for c in range(3):
                acc = 0.0
                for j in range(N_ACTIVE):
                    acc += jac[r, j] * jac[c, j]
                gram[r, c] = acc + (damping2 if r == c else 0.0)
        inv = np.linalg.inv(gram)
        err = np.array([target[0] - p[0], target[1] - p[1], target[2] - p[2]])
        pv = np.empty(N_ACTIVE)
        for j in range(N_ACTIVE):
            pv[j] = pull * (home_deg[j] - q[j]) * _DEG2RAD
        jpv = jac @ pv  # (3,)
        x = inv @ (err - jpv)  # step = J+ e + (I - J+ J) pv, with J+ = J^T (J J^T + d^2 I)^-1
        for j in range(N_ACTIVE):
            step = pv[j]
            for r in range(3):
                step += jac[r, j] * x[r]
            step = min(10.0, max(-10.0, step / _DEG2RAD))
            q[j] = min(hi[j], max(lo[j], q[j] + step))
    p = _pose(q, _DEG2RAD)
    q_out[:] = q
    return math.sqrt((p[0] - target[0]) ** 2 + (p[1] - target[1]) ** 2 + (p[2] - target[2]) ** 2)


@numba.njit(cache=True)
def _posture(target, lo, hi, elbow_deg, mirror, home, seed):
    """The home posture and IK seed (7,) degrees for one target: facing it (``mirror`` 0:
    joint 1 at its azimuth, the elbow bent by ``elbow_deg``) or mirrored over the shoulder
    (1: joint 1 turned away by 180 degrees, shoulder and elbow the other way)."""
    azimuth = math.atan2(target[1], target[0]) / _DEG2RAD
    sign = 1.0 if mirror == 0 else -1.0
    facing = azimuth
    if mirror == 1:
        facing = azimuth - 180.0 if azimuth > 0 else azimuth + 180.0
    home[:] = 0.0
    home[0] = min(hi[0], max(lo[0], facing))
    home[3] = min(hi[3], max(lo[3], -sign * elbow_deg))
    seed[:] = home
    seed[1] = min(hi[1], max(lo[1], 20.0 * sign))


@numba.njit(cache=True)
def _posture_ik(targets, lo, hi, elbow_deg, iterations, mirror, q_out, miss_out):
    """IK from one posture (``mirror`` 0 facing, 1 mirrored; see :func:`_posture`) for each
    target (n, 3), pulled towards that posture in the null space: ``q_out`` (n, 7)
    degrees, ``miss_out`` (n,) metres."""
    home = np.zeros(N_JOINTS)
    seed = np.zeros(N_JOINTS)
    for k in range(targets.shape[0]):
        _posture(targets[k], lo, hi, elbow_deg, mirror, home, seed)
        miss_out[k] = _dls_ik(targets[k], seed, home, 0.05, lo, hi, iterations, q_out[k])
