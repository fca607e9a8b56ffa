"""Compiled (numba) kernels of the Lie-group operations on ``[free-flyer, Euclidean joints]``.

These are the compiled twins of the pinocchio calls the MPC makes in its hot path, written from
pinocchio's own formulas (``spatial/explog*.hpp``, ``liegroup/special-euclidean.hpp``, including
the Taylor branches and their thresholds) so that the two agree to rounding (tested to 1e-12).

Layouts are pinocchio's: a configuration is ``q = [r (3), quaternion x y z w (4), q_arm (n)]``,
a tangent vector ``v = [v_local (3), omega_local (3), dq_arm (n)]`` (the base's body twist), and
a motion ``(v, w)`` is linear first. For the free flyer,

    integrate(q, v)   = q (+) v : M exp6(v)       (quaternion product, sign kept near q),
    difference(q0, q1) = log6(M0^-1 M1),
    dIntegrate/dq = Ad(exp6(v)^-1),    dIntegrate/dv = Jexp6(v),
    dDifference/dq1 = Jlog6(M0^-1 M1),

and the arm joints are Euclidean (identity Jacobians). ``out`` arguments are written in place.
Small vectors and quaternions travel as tuples of scalars (private helpers), so no kernel
allocates on the heap: an allocation costs about 80 ns here, as much as a 3x3 product.
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import helper, kernel

__all__ = [
    "quat_to_rot", "quat_exp3", "log3", "jlog3", "jexp3", "jexp6",
    "config_integrate", "config_difference", "config_interpolate", "config_dintegrate",
    "config_ddifference_q1", "normalize_quaternion", "retract_kernel",
]

_EPS = float(np.finfo(np.float64).eps)
_PREC2 = _EPS ** (1.0 / 3.0)   # pinocchio's TaylorSeriesExpansion::precision<2>()
_PREC3 = _EPS ** (1.0 / 4.0)   # precision<3>()


# --------------------------------------------------------------------------- scalar helpers
@helper
def _qmul(ax, ay, az, aw, bx, by, bz, bw):
    """Hamilton product ``a b`` of quaternions (x, y, z, w)."""
    return (aw * bx + bw * ax + ay * bz - az * by,
            aw * by + bw * ay + az * bx - ax * bz,
            aw * bz + bw * az + ax * by - ay * bx,
            aw * bw - ax * bx - ay * by - az * bz)


@helper
def _qrot(qx, qy, qz, qw, vx, vy, vz):
    """``q v q^-1`` (Eigen's ``_transformVector``); pass ``-qx, -qy, -qz`` for the inverse."""
    ux = 2.0 * (qy * vz - qz * vy)
    uy = 2.0 * (qz * vx - qx * vz)
    uz = 2.0 * (qx * vy - qy * vx)
    return (vx + qw * ux + (qy * uz - qz * uy),
            vy + qw * uy + (qz * ux - qx * uz),
            vz + qw * uz + (qx * uy - qy * ux))


@helper
def _qexp3(wx, wy, wz):
    """Unit quaternion of the rotation vector w [rad] (pinocchio's ``quaternion::exp3``)."""
    t2 = wx * wx + wy * wy + wz * wz
    if t2 > _PREC3:
        t = math.sqrt(t2 + _EPS * _EPS)
        s = math.sin(0.5 * t) / t
        return s * wx, s * wy, s * wz, math.cos(0.5 * t)
    t2_2 = 0.25 * t2
    s = 0.5 * (1.0 - t2_2 / 6.0 + t2_2 * t2_2 / 120.0)
    return s * wx, s * wy, s * wz, 1.0 - 0.5 * t2_2 + t2_2 * t2_2 / 24.0


#: :func:`_qexp3` for the kernels of other modules.
quat_exp3 = _qexp3


@helper
def _qlog3(x, y, z, w):
    """``(theta, rotation vector)`` of a quaternion (pinocchio's ``quaternion::log3``)."""
    norm_sq = x * x + y * y + z * z
    norm = math.sqrt(norm_sq + _EPS * _EPS)
    pos_neg = 1.0 if w >= 0.0 else -1.0
    qw = pos_neg * w
    if norm_sq < _PREC2:
        y_x = norm / qw
        theta = 2.0 * (1.0 - norm_sq / (qw * qw) / 3.0) * y_x
        th2_2 = theta * theta / 4.0
        inv_sinc = 2.0 * (1.0 + th2_2 / 6.0 + 7.0 / 360.0 * th2_2 * th2_2)
    else:
        theta_2 = math.atan2(norm, qw)
        theta = 2.0 * theta_2
        inv_sinc = theta / math.sin(theta_2)
    s = inv_sinc * pos_neg
    return theta, s * x, s * y, s * z


@helper
def _cross(ax, ay, az, bx, by, bz):
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@helper
def _relative(q0, q1):
    """``M0^-1 M1`` of two free-flyer poses: its translation and quaternion."""
    px, py, pz = _qrot(-q0[3], -q0[4], -q0[5], q0[6], q1[0] - q0[0], q1[1] - q0[1], q1[2] - q0[2])
    dx, dy, dz, dw = _qmul(-q0[3], -q0[4], -q0[5], q0[6], q1[3], q1[4], q1[5], q1[6])
    return px, py, pz, dx, dy, dz, dw


@helper
def _jlog6_coefficients(t):
    """``(beta, beta_dot / theta)`` of pinocchio's Jlog6 and Jexp6 at the angle t."""
    if t < _PREC3:
        return 1.0 / 12.0 + t * t / 720.0, 1.0 / 360.0
    tinv = 1.0 / t
    t2inv = tinv * tinv
    st, ct = math.sin(t), math.cos(t)
    inv_2_2ct = 1.0 / (2.0 * (1.0 - ct))
    return (t2inv - st * tinv * inv_2_2ct,
            -2.0 * t2inv * t2inv + (1.0 + st * tinv) * t2inv * inv_2_2ct)


# --------------------------------------------------------------------------- public kernels
@kernel
def quat_to_rot(x, y, z, w, R):
    """Rotation matrix of the unit quaternion (x, y, z, w) into R (3, 3) (Eigen's formula)."""
    tx, ty, tz = 2.0 * x, 2.0 * y, 2.0 * z
    twx, twy, twz = tx * w, ty * w, tz * w
    txx, txy, txz = tx * x, ty * x, tz * x
    tyy, tyz, tzz = ty * y, tz * y, tz * z
    R[0, 0] = 1.0 - (tyy + tzz)
    R[0, 1] = txy - twz
    R[0, 2] = txz + twy
    R[1, 0] = txy + twz
    R[1, 1] = 1.0 - (txx + tzz)
    R[1, 2] = tyz - twx
    R[2, 0] = txz - twy
    R[2, 1] = tyz + twx
    R[2, 2] = 1.0 - (txx + tyy)


@kernel
def normalize_quaternion(q, start):
    """Rescale ``q[start:start+4]`` to unit length (exactly, by its norm)."""
    n = math.sqrt(q[start] * q[start] + q[start + 1] * q[start + 1]
                  + q[start + 2] * q[start + 2] + q[start + 3] * q[start + 3])
    for i in range(4):
        q[start + i] /= n


@kernel
def config_integrate(q, v, out):
    """``out = q (+) v`` for a free-flyer + Euclidean-joint configuration (pinocchio's
    ``integrate``: SE(3) exponential on the base, sum on the arm)."""
    vx, vy, vz, wx, wy, wz = v[0], v[1], v[2], v[3], v[4], v[5]
    t2 = wx * wx + wy * wy + wz * wz + _EPS * _EPS
    t = math.sqrt(t2)
    if t < _PREC3:
        a_wxv = 0.5 - t2 / 24.0
        a_w2 = 1.0 / 6.0 - t2 / 120.0
    else:
        st, ct = math.sin(t), math.cos(t)
        a_wxv = (1.0 - ct) / t2
        a_w2 = (t - st) / t2 / t
    cx, cy, cz = _cross(wx, wy, wz, vx, vy, vz)
    ccx, ccy, ccz = _cross(wx, wy, wz, cx, cy, cz)
    qx, qy, qz, qw = q[3], q[4], q[5], q[6]
    rx, ry, rz = _qrot(qx, qy, qz, qw, vx + a_wxv * cx + a_w2 * ccx, vy + a_wxv * cy + a_w2 * ccy,
                       vz + a_wxv * cz + a_w2 * ccz)
    out[0], out[1], out[2] = rx + q[0], ry + q[1], rz + q[2]
    ex, ey, ez, ew = _qexp3(wx, wy, wz)
    x, y, z, w = _qmul(qx, qy, qz, qw, ex, ey, ez, ew)
    if x * qx + y * qy + z * qz + w * qw < 0.0:
        x, y, z, w = -x, -y, -z, -w
    alpha = (3.0 - (x * x + y * y + z * z + w * w)) / 2.0  # pinocchio's firstOrderNormalize
    out[3], out[4], out[5], out[6] = alpha * x, alpha * y, alpha * z, alpha * w
    for i in range(7, q.shape[0]):
        out[i] = q[i] + v[i - 1]


@kernel
def config_difference(q0, q1, out):
    """``out = q1 (-) q0`` (pinocchio's ``difference(q0, q1)``), tangent (nv,)."""
    px, py, pz, dx, dy, dz, dw = _relative(q0, q1)
    theta, wx, wy, wz = _qlog3(dx, dy, dz, dw)
    t2 = wx * wx + wy * wy + wz * wz
    if theta <= _PREC3:
        beta = (1.0 / 3.0 - t2 / 4.0 / 45.0) / 4.0
    else:
        ct_2 = (1.0 if dw >= 0.0 else -1.0) * dw
        st_2 = math.sqrt(dx * dx + dy * dy + dz * dz + _EPS * _EPS)
        beta = 1.0 / t2 - ct_2 / st_2 * 0.5 / theta
    cx, cy, cz = _cross(wx, wy, wz, px, py, pz)
    ccx, ccy, ccz = _cross(wx, wy, wz, cx, cy, cz)
    out[0] = px - 0.5 * cx + beta * ccx
    out[1] = py - 0.5 * cy + beta * ccy
    out[2] = pz - 0.5 * cz + beta * ccz
    out[3], out[4], out[5] = wx, wy, wz
    for i in range(7, q0.shape[0]):
        out[i - 1] = q1[i] - q0[i]


@kernel
def config_interpolate(q0, q1, u, out, scratch):
    """``out = q0 (+) u (q1 (-) q0)`` (pinocchio's ``interpolate``); ``scratch``: (nv,)."""
    config_difference(q0, q1, scratch)
    for i in range(scratch.shape[0]):
        scratch[i] *= u
    config_integrate(q0, scratch, out)


@helper
def _log3_scalars(r00, r01, r02, r10, r11, r12, r20, r21, r22):
    """``(theta, rotation vector)`` of a rotation matrix (pinocchio's ``log3``, renormalising
    the matrix first)."""
    n0 = math.sqrt(r00 * r00 + r10 * r10 + r20 * r20)
    n1 = math.sqrt(r01 * r01 + r11 * r11 + r21 * r21)
    a0, a1, a2 = r00 / n0, r10 / n0, r20 / n0
    b0, b1, b2 = r01 / n1, r11 / n1, r21 / n1
    c0, c1, c2 = _cross(a0, a1, a2, b0, b1, b2)
    a0, a1, a2 = _cross(b0, b1, b2, c0, c1, c2)
    # Rn = [a b c] (columns)
    tr = a0 + b1 + c2
    cos_value = (tr - 1.0) / 2.0
    ax = 0.5 * (b2 - c1)
    ay = 0.5 * (c0 - a2)
    az = 0.5 * (a1 - b0)
    if cos_value >= -1.0 + _PREC2:
        if tr <= 3.0 - _PREC2:
            theta = math.acos(cos_value)
        else:
            theta = math.sqrt(2.0 * (1.0 - cos_value) + _EPS * _EPS)
        if theta >= _PREC2:
            t = theta / math.sin(theta)
        else:
            n2 = ax * ax + ay * ay + az * az
            t = 1.0 + n2 / 6.0 + n2 * n2 * 3.0 / 40.0
        return theta, t * ax, t * ay, t * az
    # near pi: the axis from the dominant diagonal entry (pinocchio's compute_theta_axis),
    # rotating the indices so that i0 is the dominant one: (i0, i1, i2) = (0,1,2), (1,2,0), (2,0,1)
    v0, v1, v2 = 2.0 * a0 - tr + 1.0, 2.0 * b1 - tr + 1.0, 2.0 * c2 - tr + 1.0
    if v0 >= v1 and v0 >= v2:
        val, r_i1i0, r_i0i1, r_i2i0, r_i0i2, r_i2i1, r_i1i2 = v0, a1, b0, a2, c0, b2, c1
        i0 = 0
    elif v1 >= v2:
        val, r_i1i0, r_i0i1, r_i2i0, r_i0i2, r_i2i1, r_i1i2 = v1, b2, c1, b0, a1, c0, a2
        i0 = 1
    else:
        val, r_i1i0, r_i0i1, r_i2i0, r_i0i2, r_i2i1, r_i1i2 = v2, c0, a2, c1, b2, a1, b0
        i0 = 2
    sign = 1.0 if r_i2i1 >= r_i1i2 else -1.0
    s = math.sqrt(val + _EPS + _EPS * _EPS) * sign
    e0 = s / 2.0
    e1 = 1.0 / (2.0 * s) * (r_i1i0 + r_i0i1)
    e2 = 1.0 / (2.0 * s) * (r_i2i0 + r_i0i2)
    wq = 1.0 / (2.0 * s) * (r_i2i1 - r_i1i2)
    axis_norm = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    theta = 2.0 * math.atan2(axis_norm, wq)
    k = theta / axis_norm
    if i0 == 0:
        return theta, k * e0, k * e1, k * e2
    if i0 == 1:
        return theta, k * e2, k * e0, k * e1
    return theta, k * e1, k * e2, k * e0


@kernel
def log3(R, out):
    """Rotation vector [rad] of a rotation matrix into out (pinocchio's ``log3``); returns theta."""
    theta, wx, wy, wz = _log3_scalars(R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2],
                                      R[2, 0], R[2, 1], R[2, 2])
    out[0], out[1], out[2] = wx, wy, wz
    return theta


@kernel
def jlog3(theta, w, out):
    """Right Jacobian of log3 at the rotation of angle theta and vector w (pinocchio's Jlog3)."""
    _jlog3_into(theta, w[0], w[1], w[2], out, 0, 0)


@helper
def _jlog3_into(theta, w0, w1, w2, out, r0, c0):
    """Jlog3 into the block ``out[r0:r0+3, c0:c0+3]``."""
    if theta < _PREC3:
        alpha = 1.0 / 12.0 + theta * theta / 720.0
        diag = 0.5 * (2.0 - theta * theta / 6.0)
    else:
        st, ct = math.sin(theta), math.cos(theta)
        st_1mct = st / (1.0 - ct)
        alpha = 1.0 / (theta * theta) - st_1mct / (2.0 * theta)
        diag = 0.5 * (theta * st_1mct)
    out[r0 + 0, c0 + 0] = alpha * w0 * w0 + diag
    out[r0 + 1, c0 + 1] = alpha * w1 * w1 + diag
    out[r0 + 2, c0 + 2] = alpha * w2 * w2 + diag
    out[r0 + 0, c0 + 1] = alpha * w0 * w1 - 0.5 * w2
    out[r0 + 1, c0 + 0] = alpha * w1 * w0 + 0.5 * w2
    out[r0 + 0, c0 + 2] = alpha * w0 * w2 + 0.5 * w1
    out[r0 + 2, c0 + 0] = alpha * w2 * w0 - 0.5 * w1
    out[r0 + 1, c0 + 2] = alpha * w1 * w2 - 0.5 * w0
    out[r0 + 2, c0 + 1] = alpha * w2 * w1 + 0.5 * w0


@kernel
def jexp3(r, out):
    """Right Jacobian of exp3 at the rotation vector r (pinocchio's Jexp3)."""
    _jexp3_into(r[0], r[1], r[2], out, 0, 0)


@helper
def _jexp3_into(r0_, r1_, r2_, out, r0, c0):
    n2 = r0_ * r0_ + r1_ * r1_ + r2_ * r2_
    n = math.sqrt(n2)
    if n < _PREC3:
        a = 1.0 - n2 / 6.0
        b = -0.5 - n2 / 24.0
        c = 1.0 / 6.0 - n2 / 120.0
    else:
        sn, cn = math.sin(n), math.cos(n)
        a = sn / n
        b = -(1.0 - cn) / n2
        c = (1.0 - a) / n2
    r = (r0_, r1_, r2_)
    for i in range(3):
        for j in range(3):
            out[r0 + i, c0 + j] = c * r[i] * r[j]
        out[r0 + i, c0 + i] += a
    out[r0 + 0, c0 + 1] += -b * r2_
    out[r0 + 1, c0 + 0] += b * r2_
    out[r0 + 0, c0 + 2] += b * r1_
    out[r0 + 2, c0 + 0] += -b * r1_
    out[r0 + 1, c0 + 2] += -b * r0_
    out[r0 + 2, c0 + 1] += b * r0_


@helper
def _jexp6_into(v, out):
    """Right Jacobian of exp6 at ``v[:6] = (linear, angular)`` into out[:6, :6] (pinocchio's
    Jexp6)."""
    vx, vy, vz, wx, wy, wz = v[0], v[1], v[2], v[3], v[4], v[5]
    t2 = wx * wx + wy * wy + wz * wz
    beta, bdot = _jlog6_coefficients(math.sqrt(t2))
    _jexp3_into(wx, wy, wz, out, 3, 3)
    J = out  # J3 in out[3:6, 3:6]
    for i in range(3):
        for j in range(3):
            out[i, j] = J[3 + i, 3 + j]
            out[3 + i, j] = 0.0
    p0 = J[3, 3] * vx + J[4, 3] * vy + J[5, 3] * vz
    p1 = J[3, 4] * vx + J[4, 4] * vy + J[5, 4] * vz
    p2 = J[3, 5] * vx + J[4, 5] * vy + J[5, 5] * vz
    w = (wx, wy, wz)
    p = (p0, p1, p2)
    wTp = wx * p0 + wy * p1 + wz * p2
    g = t2 * bdot + 2.0 * beta
    # M = skew(0.5 p) + bdot wTp w w^T - g p w^T + wTp beta I + beta w p^T;  TR = -J3 M
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                m = (bdot * wTp) * w[k] * w[j] - g * p[k] * w[j] + beta * w[k] * p[j]
                if k == j:
                    m += wTp * beta
                acc += J[3 + i, 3 + k] * m
            # the skew(0.5 p) part of M
            if j == 0:
                acc += J[3 + i, 4] * (0.5 * p2) - J[3 + i, 5] * (0.5 * p1)
            elif j == 1:
                acc += -J[3 + i, 3] * (0.5 * p2) + J[3 + i, 5] * (0.5 * p0)
            else:
                acc += J[3 + i, 3] * (0.5 * p1) - J[3 + i, 4] * (0.5 * p0)
            out[i, 3 + j] = -acc


@kernel
def jexp6(v, out):
    """Right Jacobian of exp6 at the motion ``v[:6] = (linear, angular)`` (pinocchio's Jexp6),
    written into out[:6, :6]."""
    _jexp6_into(v, out)


@kernel
def config_dintegrate(v, jq, jv):
    """``jq = d(q (+) v)/dq`` and ``jv = d(q (+) v)/dv`` (nv, nv) for the tangent v
    (pinocchio's dIntegrate ARG0 and ARG1: Ad(exp6(v)^-1) and Jexp6(v) on the free flyer,
    identity on the arm)."""
    nv = v.shape[0]
    for i in range(nv):
        for j in range(nv):
            jq[i, j] = 0.0
            jv[i, j] = 0.0
    for i in range(6, nv):
        jq[i, i] = 1.0
        jv[i, i] = 1.0
    # exp6(v) = (R, p) (pinocchio's SE(3) exp6), then Ad(M^-1) = [[R^T, -R^T [p]x], [0, R^T]]
    vx, vy, vz, wx, wy, wz = v[0], v[1], v[2], v[3], v[4], v[5]
    t2 = wx * wx + wy * wy + wz * wz + _EPS * _EPS
    t = math.sqrt(t2)
    if t < _PREC3:
        a_wxv = 0.5 - t2 / 24.0
        a_v = 1.0 - t2 / 6.0
        a_w = 1.0 / 6.0 - t2 / 120.0
        diag = 1.0 - t2 / 2.0
    else:
        st, ct = math.sin(t), math.cos(t)
        a_wxv = (1.0 - ct) / t2
        a_v = st / t
        a_w = (1.0 - a_v) / t2
        diag = ct
    wv = wx * vx + wy * vy + wz * vz
    cx, cy, cz = _cross(wx, wy, wz, vx, vy, vz)
    p = (a_v * vx + a_w * wv * wx + a_wxv * cx, a_v * vy + a_w * wv * wy + a_wxv * cy,
         a_v * vz + a_w * wv * wz + a_wxv * cz)
    w = (wx, wy, wz)
    for i in range(3):
        for j in range(3):
            jq[j, i] = a_wxv * w[i] * w[j]  # R[i, j] goes to jq[j, i] (R^T)
        jq[i, i] += diag
    jq[1, 0] -= a_v * wz   # R[0, 1]
    jq[0, 1] += a_v * wz   # R[1, 0]
    jq[2, 0] += a_v * wy   # R[0, 2]
    jq[0, 2] -= a_v * wy   # R[2, 0]
    jq[2, 1] -= a_v * wx   # R[1, 2]
    jq[1, 2] += a_v * wx   # R[2, 1]
    for i in range(3):
        for j in range(3):
            jq[3 + i, 3 + j] = jq[i, j]
    for i in range(3):
        # row i of -R^T [p]x
        r0, r1, r2 = jq[i, 0], jq[i, 1], jq[i, 2]
        jq[i, 3] = -(r1 * p[2] - r2 * p[1])
        jq[i, 4] = -(r2 * p[0] - r0 * p[2])
        jq[i, 5] = -(r0 * p[1] - r1 * p[0])
    _jexp6_into(v, jv)


@kernel
def config_ddifference_q1(q0, q1, out):
    """``out = d(q1 (-) q0)/dq1`` (nv, nv): Jlog6(M0^-1 M1) on the free flyer, identity on the
    arm (pinocchio's dDifference ARG1)."""
    nv = q0.shape[0] - 1
    for i in range(nv):
        for j in range(nv):
            out[i, j] = 0.0
    for i in range(6, nv):
        out[i, i] = 1.0
    px, py, pz, dx, dy, dz, dw = _relative(q0, q1)
    # the rotation matrix of the relative quaternion and its log (pinocchio's Jlog6 path)
    tx, ty, tz = 2.0 * dx, 2.0 * dy, 2.0 * dz
    twx, twy, twz = tx * dw, ty * dw, tz * dw
    txx, txy, txz = tx * dx, ty * dx, tz * dx
    tyy, tyz, tzz = ty * dy, tz * dy, tz * dz
    t, wx, wy, wz = _log3_scalars(1.0 - (tyy + tzz), txy - twz, txz + twy,
                                  txy + twz, 1.0 - (txx + tzz), tyz - twx,
                                  txz - twy, tyz + twx, 1.0 - (txx + tyy))
    _jlog3_into(t, wx, wy, wz, out, 0, 0)
    for i in range(3):
        for j in range(3):
            out[3 + i, 3 + j] = out[i, j]
    beta, bdot = _jlog6_coefficients(t)
    t2 = t * t
    w = (wx, wy, wz)
    p = (px, py, pz)
    wTp = wx * px + wy * py + wz * pz
    g = t2 * bdot + 2.0 * beta
    # C = (bdot wTp w - g p) w^T + beta w p^T + wTp beta I + skew(0.5 p);  B = C A
    for i in range(3):
        tmp = (bdot * wTp) * w[i] - g * p[i]
        for j in range(3):
            acc = 0.0
            for k in range(3):
                c = tmp * w[k] + beta * w[i] * p[k]
                if i == k:
                    c += wTp * beta
                acc += c * out[k, j]
            if i == 0:
                acc += -0.5 * pz * out[1, j] + 0.5 * py * out[2, j]
            elif i == 1:
                acc += 0.5 * pz * out[0, j] - 0.5 * px * out[2, j]
            else:
                acc += -0.5 * py * out[0, j] + 0.5 * px * out[1, j]
            out[i, 3 + j] = acc


@kernel
def retract_kernel(X, dX, alpha, out):
    """``out[k] = X[k] (+) alpha dX[k]`` for every node, quaternions renormalised."""
    step = np.empty(dX.shape[1])
    for k in range(X.shape[0]):
        for i in range(dX.shape[1]):
            step[i] = alpha * dX[k, i]
        config_integrate(X[k], step, out[k])
        normalize_quaternion(out[k], 3)
