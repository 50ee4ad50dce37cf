#!/usr/bin/env python3
"""Independent cross-check of zpm with CasADi + IPOPT on the same LG transcription.

For every problem file: run `zpm solve FILE --json --out WORK/NAME`, read
zpm's final mesh and solution from WORK/NAME/trajectory.json, build the same
Legendre-Gauss (LG) multi-segment NLP in CasADi (nondimensional units of
docs/model.md, section 3), and solve it with IPOPT from two starts:

  (a) zpm's solution,
  (b) linear MRP interpolation from sigma0 to sigma(T) with the matching
      rates, h = h0, u = 0, p = |h0|.

For each solution: IPOPT status, iterations, objective (SI), peak |h| at the
state points, on a dense grid of the state polynomials (2001 points) and
along an open-loop propagation (DOP853, rtol 1e-10, atol 1e-12, segment by
segment with the Lagrange control interpolant), and the hot IPOPT wall time
(second solve of an already built solver from the same start).

Writes last_run.md and last_run.json next to this script (or --out-dir).
Nothing here reads zpm's source; the model is re-implemented from
docs/model.md.
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import subprocess
import sys
import time
import traceback

import numpy as np

try:
    import casadi as ca
except ImportError:  # pragma: no cover
    sys.exit("casadi is required: pip install -r bench/peer/requirements.txt")
from scipy.integrate import solve_ivp

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.normpath(os.path.join(HERE, "..", ".."))

EARTH_MU = 3.986004418e14  # m^3/s^2
EARTH_R_KM = 6378.137
DENSE_POINTS = 2001
OBJ_FLAG_REL = 5e-4  # 0.05 %

# ----------------------------------------------------------------------------
# Model (scalar-generic: works on Python floats and on CasADi SX scalars)
# ----------------------------------------------------------------------------


def cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def matvec(m, v):
    return [m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2] for i in range(3)]


def dcm_col(s, j):
    """Column j of C(s) = I + (8[s x]^2 - 4(1 - s's)[s x]) / (1 + s's)^2."""
    s2 = dot(s, s)
    d = (1 + s2) ** 2
    e = [0.0, 0.0, 0.0]
    e[j] = 1.0
    sq = [s[i] * s[j] - e[i] * s2 for i in range(3)]  # [s x]^2 e_j
    cr = cross(s, e)  # [s x] e_j
    return [e[i] + (8 * sq[i] - 4 * (1 - s2) * cr[i]) / d for i in range(3)]


def gmat_vec(s, w):
    """G(s) w with G = 1/4 [(1 - s's) I + 2 s s' + 2 [s x]]."""
    s2 = dot(s, s)
    sw = dot(s, w)
    c = cross(s, w)
    return [0.25 * ((1 - s2) * w[i] + 2 * s[i] * sw + 2 * c[i]) for i in range(3)]


def gmat_t_vec(s, w):
    """G(s)' w."""
    s2 = dot(s, s)
    sw = dot(s, w)
    c = cross(s, w)
    return [0.25 * ((1 - s2) * w[i] + 2 * s[i] * sw - 2 * c[i]) for i in range(3)]


def orbit_rate_body(s):
    """omega_o(s) = -C(s) y  (nondimensional, n = 1)."""
    c = dcm_col(s, 1)
    return [-c[0], -c[1], -c[2]]


class Model:
    """Nondimensional station model: n = 1, J/J_ref, w/(J_ref n^2)."""

    def __init__(self, jbar, gg, wbar):
        self.J = [list(map(float, r)) for r in jbar]
        self.Jinv = [list(map(float, r)) for r in np.linalg.inv(np.array(jbar))]
        self.gg = bool(gg)
        self.w = [float(v) for v in wbar]

    def f(self, x, u):
        s, w, h = x[0:3], x[3:6], x[6:9]
        wo = orbit_rate_body(s)
        sdot = gmat_vec(s, [w[i] - wo[i] for i in range(3)])
        jw = matvec(self.J, w)
        wxjw = cross(w, jw)
        tq = [-wxjw[i] + u[i] + self.w[i] for i in range(3)]
        if self.gg:
            c3 = dcm_col(s, 2)
            tg = cross(c3, matvec(self.J, c3))
            tq = [tq[i] + 3 * tg[i] for i in range(3)]
        wdot = matvec(self.Jinv, tq)
        wxh = cross(w, h)
        hdot = [-u[i] - wxh[i] for i in range(3)]
        return sdot + wdot + hdot


# ----------------------------------------------------------------------------
# Problem file -> resolved problem (SI) and units
# ----------------------------------------------------------------------------


def axis_angle_dcm(e, phi):
    e = np.asarray(e, float) / np.linalg.norm(e)
    sx = np.array([[0, -e[2], e[1]], [e[2], 0, -e[0]], [-e[1], e[0], 0]])
    return math.cos(phi) * np.eye(3) + (1 - math.cos(phi)) * np.outer(e, e) - math.sin(phi) * sx


def dcm_np(s):
    return np.array([dcm_col(list(map(float, s)), j) for j in range(3)]).T


def mrp_from_dcm(c):
    """Principal-set MRP of a DCM (via the quaternion with q0 >= 0)."""
    tr = np.trace(c)
    cand = [tr, c[0, 0], c[1, 1], c[2, 2]]
    b = int(np.argmax(cand))
    if b == 0:
        q0 = 0.5 * math.sqrt(1 + tr)
        f = 0.25 / q0
        q = (q0, (c[1, 2] - c[2, 1]) * f, (c[2, 0] - c[0, 2]) * f, (c[0, 1] - c[1, 0]) * f)
    elif b == 1:
        q1 = 0.5 * math.sqrt(1 + 2 * c[0, 0] - tr)
        f = 0.25 / q1
        q = ((c[1, 2] - c[2, 1]) * f, q1, (c[0, 1] + c[1, 0]) * f, (c[2, 0] + c[0, 2]) * f)
    elif b == 2:
        q2 = 0.5 * math.sqrt(1 + 2 * c[1, 1] - tr)
        f = 0.25 / q2
        q = ((c[2, 0] - c[0, 2]) * f, (c[0, 1] + c[1, 0]) * f, q2, (c[1, 2] + c[2, 1]) * f)
    else:
        q3 = 0.5 * math.sqrt(1 + 2 * c[2, 2] - tr)
        f = 0.25 / q3
        q = ((c[0, 1] - c[1, 0]) * f, (c[2, 0] + c[0, 2]) * f, (c[1, 2] + c[2, 1]) * f, q3)
    sgn = -1.0 if q[0] < 0 else 1.0
    return np.array(q[1:]) * sgn / (1 + q[0] * sgn)


class NotModelled(Exception):
    """A problem-file key this peer does not model: the problem is skipped
    (a row saying so), never compared against a different problem."""


# Keys the peer NLP leaves out; a file that sets one is not compared.
NOT_MODELLED = (("environment", "aero_torque_Nm"),)


def check_modelled(spec):
    for section, key in NOT_MODELLED:
        if (spec.get(section) or {}).get(key) is not None:
            raise NotModelled(f"{section}.{key} is not modelled by the peer")


def attitude_mrp(att):
    """Principal MRP of a problem-file attitude ({"quaternion": [q0..q3]},
    scalar first, or {"mrp": [...]}; docs/problem-file.md, maneuver)."""
    if att.get("mrp") is not None:
        return np.asarray(att["mrp"], float)
    q = np.asarray(att["quaternion"], float)
    q = q / np.linalg.norm(q)
    if q[0] < 0:
        q = -q
    return q[1:] / (1 + q[0])


def per_axis(v):
    """A limit given as one number or per body axis, as three numbers."""
    if v is None:
        return None
    return np.asarray(v if isinstance(v, list) else [v, v, v], float)


def resolve_problem(spec):
    check_modelled(spec)
    orb = spec["orbit"]
    if orb.get("rate_rad_s") is not None:
        n = float(orb["rate_rad_s"])
    else:
        r = (EARTH_R_KM + float(orb["altitude_km"])) * 1e3
        n = math.sqrt(EARTH_MU / r**3)
    jin = spec["station"]["inertia_kg_m2"]
    J = np.diag(jin) if not isinstance(jin[0], list) else np.array(jin, float)
    J = np.asarray(J, float)
    jref = np.trace(J) / 3.0
    man = spec["maneuver"]
    if man.get("initial_attitude") is not None:
        sigma0 = attitude_mrp(man["initial_attitude"])
    else:
        sigma0 = np.asarray(man.get("initial_mrp", [0, 0, 0]), float)
    if man.get("final_attitude") is not None:
        sigma_f = attitude_mrp(man["final_attitude"])
    else:
        ax = man["axis"]
        if isinstance(ax, str):
            e = np.eye(3)[{"roll": 0, "pitch": 1, "yaw": 2}[ax]]
        else:
            e = np.asarray(ax, float)
            e = e / np.linalg.norm(e)
        phi = math.radians(float(man["angle_deg"]))
        sigma_f = mrp_from_dcm(axis_angle_dcm(e, phi) @ dcm_np(sigma0))
    env = spec.get("environment", {}) or {}
    obj = spec.get("objective", {}) or {}
    kind = obj.get("kind", "peak-momentum")
    wu = obj.get("torque_weight_per_Nm")
    if wu is None:
        wu = 1e-3 / (jref * n * n)
    w0 = man.get("initial_rate_rad_s")
    wf = man.get("final_rate_rad_s")
    cons = spec.get("constraints", {}) or {}
    return {
        "n": n,
        "J": J,
        "jref": jref,
        "duration_s": float(man["duration_s"]),
        "sigma0": sigma0,
        "sigma_f_file": sigma_f,
        "h0_Nms": np.asarray(man.get("initial_momentum_Nms", [0, 0, 0]), float),
        "hf_Nms": (None if man.get("final_momentum_Nms") is None
                   else np.asarray(man["final_momentum_Nms"], float)),
        "gg": bool(env.get("gravity_gradient", False)),
        "w_Nm": np.asarray(env.get("disturbance_torque_Nm", [0, 0, 0]), float),
        "kind": kind,
        "wu": float(wu),
        "wp_per_s": float(obj.get("peak_weight_per_s", 0.1)),
        "we": float(obj.get("energy_weight", 1.0)),
        "omega0_rad_s": None if w0 is None else np.asarray(w0, float),
        "omegaf_rad_s": None if wf is None else np.asarray(wf, float),
        "mrp_max": float(cons.get("mrp_norm_max", 1.0) if cons.get("mrp_norm_max") is not None else 1.0),
        "torque_max_Nm": cons.get("torque_max_Nm"),
        "rate_max_rad_s": per_axis(cons.get("rate_max_rad_s")),
        "momentum_component_max_Nms": per_axis(cons.get("momentum_component_max_Nms")),
        "momentum_rate_max_Nm": cons.get("momentum_rate_max_Nm"),
        "quaternion_vector_max": cons.get("quaternion_vector_max"),
        "momentum_max_Nms": cons.get("momentum_max_Nms"),
    }


# ----------------------------------------------------------------------------
# LG machinery (independent: numpy's Gauss-Legendre + barycentric formulas)
# ----------------------------------------------------------------------------


def bary_weights(pts):
    pts = np.asarray(pts, float)
    w = np.ones(len(pts))
    for j in range(len(pts)):
        for k in range(len(pts)):
            if k != j:
                w[j] *= 2.0 / (pts[j] - pts[k])
    return w


def lagrange_basis(pts, bw, x):
    d = x - pts
    hit = np.where(d == 0.0)[0]
    if len(hit):
        out = np.zeros(len(pts))
        out[hit[0]] = 1.0
        return out
    t = bw / d
    return t / t.sum()


class LgSeg:
    def __init__(self, n):
        tau, w = np.polynomial.legendre.leggauss(n)
        self.n = n
        self.tau = tau
        self.w = w
        self.support = np.concatenate([[-1.0], tau])
        self.sbw = bary_weights(self.support)
        self.nbw = bary_weights(tau)
        m = n + 1
        D = np.zeros((n, m))
        for k in range(n):
            i = k + 1
            for j in range(m):
                if j != i:
                    D[k, j] = self.sbw[j] / self.sbw[i] / (self.support[i] - self.support[j])
            D[k, i] = -D[k].sum()
        self.D = D


class Mesh:
    """Segments on [0, T] (nondimensional) from breaks on [0, 1]."""

    def __init__(self, breaks, nps, T):
        self.breaks = np.asarray(breaks, float)
        self.nps = list(map(int, nps))
        self.T = T
        self.K = len(self.nps)
        self.N = sum(self.nps)
        self.segs = [LgSeg(n) for n in self.nps]
        self.t0 = self.breaks[:-1] * T
        self.t1 = self.breaks[1:] * T
        self.hs = self.t1 - self.t0
        # state point index of segment s's start and nodes
        self.start_idx, self.node_idx, self.ctrl_idx = [], [], []
        i = c = 0
        for s in range(self.K):
            self.start_idx.append(i)
            self.node_idx.append(list(range(i + 1, i + 1 + self.nps[s])))
            self.ctrl_idx.append(list(range(c, c + self.nps[s])))
            i += 1 + self.nps[s]
            c += self.nps[s]
        self.final_idx = i
        self.npts = i + 1

    def point_times(self):
        t = []
        for s, g in enumerate(self.segs):
            t.append(self.t0[s])
            t.extend(self.t0[s] + (g.tau + 1) * self.hs[s] / 2)
        t.append(self.T)
        return np.array(t)

    def seg_of(self, t):
        s = int(np.searchsorted(self.t1, t, side="right"))
        return min(s, self.K - 1)

    def eval_state(self, X, t):
        """LG state polynomial at time t (X: npts x 9)."""
        if t >= self.T:
            return X[self.final_idx]
        s = self.seg_of(t)
        g = self.segs[s]
        tau = 2 * (t - self.t0[s]) / self.hs[s] - 1
        ell = lagrange_basis(g.support, g.sbw, tau)
        rows = [self.start_idx[s]] + self.node_idx[s]
        return ell @ X[rows]

    def eval_control(self, U, s, t):
        g = self.segs[s]
        tau = 2 * (t - self.t0[s]) / self.hs[s] - 1
        return lagrange_basis(g.tau, g.nbw, tau) @ U[self.ctrl_idx[s]]


# ----------------------------------------------------------------------------
# NLP
# ----------------------------------------------------------------------------


class Nlp:
    def __init__(self, prob, mesh, sigma_T):
        self.prob = prob
        self.mesh = mesh
        n, jref = prob["n"], prob["jref"]
        self.hunit = jref * n  # N m s per unit momentum
        self.uunit = jref * n * n  # N m per unit torque
        self.model = Model(prob["J"] / jref, prob["gg"], prob["w_Nm"] / self.uunit)
        self.eps = prob["wu"] * self.uunit
        # SI unit of the nondimensional objective (docs/problem-file.md,
        # objective): N·m·s for the peak, N²·m²·s for the torque integrals,
        # N²·m²·s³ for the momentum integral.
        self.obj_unit = {
            "peak-momentum": self.hunit,
            "torque-energy": self.uunit**2 / n,
            "peak-squared-energy": self.uunit**2 / n,
            "momentum-energy": self.hunit**2 / n,
        }[prob["kind"]]
        self.has_peak = prob["kind"] in ("peak-momentum", "peak-squared-energy")
        m = mesh
        nx, nu = 9, 3
        X = ca.SX.sym("X", nx, m.npts)
        U = ca.SX.sym("U", nu, m.N)
        p = ca.SX.sym("p")
        self.nX, self.nU = nx * m.npts, nu * m.N
        w = ca.vertcat(ca.vec(X), ca.vec(U), p)

        peak = self.has_peak
        g, lbg, ubg = [], [], []
        J = 0
        for s, seg in enumerate(m.segs):
            rows = [m.start_idx[s]] + m.node_idx[s]
            Xs = X[:, rows]
            F = []
            for k in range(seg.n):
                xk = [X[i, m.node_idx[s][k]] for i in range(nx)]
                uk = [U[i, m.ctrl_idx[s][k]] for i in range(nu)]
                F.append(ca.vertcat(*self.model.f(xk, uk)))
                u2 = uk[0] ** 2 + uk[1] ** 2 + uk[2] ** 2
                if prob["kind"] == "momentum-energy":
                    run = xk[6] ** 2 + xk[7] ** 2 + xk[8] ** 2
                elif prob["kind"] == "torque-energy":
                    run = u2
                elif prob["kind"] == "peak-squared-energy":
                    run = prob["we"] * u2
                else:
                    run = self.eps * u2
                J = J + m.hs[s] / 2 * seg.w[k] * run
            F = ca.horzcat(*F)
            # collocation  X_s D' = (h/2) F
            defect = ca.mtimes(Xs, seg.D.T) - m.hs[s] / 2 * F
            g.append(ca.vec(defect))
            lbg += [0.0] * (nx * seg.n)
            ubg += [0.0] * (nx * seg.n)
            # quadrature end = next start (or the final point)
            nxt = m.start_idx[s + 1] if s + 1 < m.K else m.final_idx
            qd = X[:, nxt] - X[:, m.start_idx[s]] - m.hs[s] / 2 * ca.mtimes(F, seg.w.reshape(-1, 1))
            g.append(qd)
            lbg += [0.0] * nx
            ubg += [0.0] * nx
        if prob["kind"] == "peak-momentum":
            J = J + p
        elif prob["kind"] == "peak-squared-energy":
            # w_p p² in N²·m²·s over obj_unit: (w_p / n) p̄²
            J = J + prob["wp_per_s"] / n * p * p

        # bounds: all free, then boundary conditions as fixed bounds
        lbx = -np.inf * np.ones(w.shape[0])
        ubx = np.inf * np.ones(w.shape[0])
        w0 = (np.array(orbit_rate_body(list(prob["sigma0"]))) if prob["omega0_rad_s"] is None
              else prob["omega0_rad_s"] / n)
        x0f = np.concatenate([prob["sigma0"], w0, prob["h0_Nms"] / self.hunit])
        fixed0 = [True] * 9
        wT = (np.array(orbit_rate_body(list(sigma_T))) if prob["omegaf_rad_s"] is None
              else prob["omegaf_rad_s"] / n)
        xTf = np.concatenate([sigma_T, wT,
                              (prob["hf_Nms"] / self.hunit) if prob["hf_Nms"] is not None else np.zeros(3)])
        fixedT = [True] * 6 + [prob["hf_Nms"] is not None] * 3
        self.x0 = x0f
        self.xT = xTf
        # per-axis bounds at every state point (the fixed ends are set below)
        for first, lim, unit in ((3, prob["rate_max_rad_s"], n),
                                 (6, prob["momentum_component_max_Nms"], self.hunit)):
            if lim is not None:
                for j in range(m.npts):
                    for i in range(3):
                        lbx[9 * j + first + i], ubx[9 * j + first + i] = -lim[i] / unit, lim[i] / unit
        for i in range(9):
            lbx[i] = ubx[i] = x0f[i]
            if fixedT[i]:
                lbx[9 * m.final_idx + i] = ubx[9 * m.final_idx + i] = xTf[i]
        ip = w.shape[0] - 1
        if peak:
            lbx[ip] = float(np.linalg.norm(x0f[6:9]))  # |h(0)| <= p with h(0) fixed
            ubx[ip] = np.inf
        else:
            lbx[ip] = ubx[ip] = 0.0

        # cones at every state point (points whose variables are all fixed are
        # constants and are left out; |h(0)| <= p became p's lower bound)
        hmax = prob.get("momentum_limit_Nms")
        smax2 = prob["mrp_max"] ** 2
        for j in range(m.npts):
            fixed_s = (j == 0) or (j == m.final_idx)
            fixed_h = (j == 0) or (j == m.final_idx and prob["hf_Nms"] is not None)
            if not fixed_s:
                g.append(ca.sumsqr(X[0:3, j]))
                lbg.append(-np.inf)
                ubg.append(smax2)
            if not fixed_h:
                hh = ca.sumsqr(X[6:9, j])
                if peak:
                    g.append(hh - p * p)
                    lbg.append(-np.inf)
                    ubg.append(0.0)
                if hmax is not None:
                    g.append(hh)
                    lbg.append(-np.inf)
                    ubg.append((hmax / self.hunit) ** 2)
        # path inequalities at the collocation nodes, normalised by their bound
        hdot_max = prob["momentum_rate_max_Nm"]
        qmax = prob["quaternion_vector_max"]
        for s_, seg in enumerate(m.segs):
            for k in range(seg.n):
                xk = X[:, m.node_idx[s_][k]]
                uk = U[:, m.ctrl_idx[s_][k]]
                if hdot_max is not None:
                    hd = -uk - ca.cross(xk[3:6], xk[6:9])
                    b2 = (hdot_max / self.uunit) ** 2
                    g.append((ca.sumsqr(hd) - b2) / b2)
                    lbg.append(-np.inf)
                    ubg.append(0.0)
                if qmax is not None:
                    qv = 2 * xk[0:3] / (1 + ca.sumsqr(xk[0:3]))
                    for i in range(3):
                        if qmax[i] < 1:
                            g.append((qv[i] ** 2 - qmax[i] ** 2) / qmax[i] ** 2)
                            lbg.append(-np.inf)
                            ubg.append(0.0)
        if prob["torque_max_Nm"] is not None:
            for c in range(m.N):
                g.append(ca.sumsqr(U[:, c]))
                lbg.append(-np.inf)
                ubg.append((float(prob["torque_max_Nm"]) / self.uunit) ** 2)

        self.g = ca.vertcat(*g)
        self.lbg, self.ubg = np.array(lbg), np.array(ubg)
        self.lbx, self.ubx = lbx, ubx
        self.w, self.J = w, J
        self.n_eq = int(np.sum(self.lbg == self.ubg))
        self.fg = ca.Function("fg", [w], [J, self.g])

    def pack(self, X, U, p):
        return np.concatenate([np.asarray(X, float).reshape(-1), np.asarray(U, float).reshape(-1), [p]])

    def unpack(self, z):
        z = np.asarray(z, float).reshape(-1)
        X = z[: self.nX].reshape(self.mesh.npts, 9)
        U = z[self.nX: self.nX + self.nU].reshape(self.mesh.N, 3)
        return X, U, float(z[-1])

    def make_solver(self, tight=False, warm=False):
        """IPOPT with default options except tol 1e-8, MUMPS, silent. `tight`
        (a diagnostic polish only): tol 1e-12 and bound_relax_factor 0, so
        the constraints hold exactly and the objective is resolved below the
        default run's ~1e-7 relative slack. `warm` (diagnostic only): a
        primal warm start (mu_init 1e-9, monotone, bound pushes 1e-9), which
        keeps IPOPT near the start instead of re-centring it at mu = 0.1."""
        opts = {
            "ipopt.tol": 1e-12 if tight else 1e-8,
            "ipopt.linear_solver": "mumps",
            "ipopt.print_level": 0,
            "print_time": False,
            "record_time": True,
            "ipopt.sb": "yes",
        }
        if tight:
            opts["ipopt.bound_relax_factor"] = 0.0
        if warm:
            opts.update({"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-9,
                         "ipopt.mu_strategy": "monotone", "ipopt.bound_push": 1e-9, "ipopt.bound_frac": 1e-9,
                         "ipopt.slack_bound_push": 1e-9, "ipopt.slack_bound_frac": 1e-9})
        return ca.nlpsol("peer", "ipopt", {"x": self.w, "f": self.J, "g": self.g}, opts)

    def violation(self, z):
        f, g = self.fg(z)
        g = np.array(g).reshape(-1)
        viol = np.maximum(0, np.maximum(self.lbg - g, g - self.ubg))
        eq = self.lbg == self.ubg
        return float(f), float(viol[eq].max(initial=0)), float(viol[~eq].max(initial=0))


# ----------------------------------------------------------------------------
# Evaluation: peaks (state points, dense), propagation
# ----------------------------------------------------------------------------


def dense_times(T):
    return T * np.arange(DENSE_POINTS) / (DENSE_POINTS - 1)


def propagate(nlp, X, U):
    """Open-loop propagation from x(0) with the LG control interpolant, segment by
    segment (restarting at each boundary, where u may jump); |h| on the dense grid."""
    m, model = nlp.mesh, nlp.model
    td = dense_times(m.T)
    x = np.array(nlp.x0, float)
    hn = [np.linalg.norm(x[6:9])]
    fevals = 0
    for s in range(m.K):
        def rhs(t, y, s=s):
            return model.f(list(y), list(m.eval_control(U, s, t)))

        inside = td[(td > m.t0[s]) & (td < m.t1[s])]
        te = np.concatenate([inside, [m.t1[s]]])
        r = solve_ivp(rhs, (m.t0[s], m.t1[s]), x, method="DOP853", rtol=1e-10, atol=1e-12, t_eval=te)
        fevals += int(r.nfev)
        if not r.success or not np.all(np.isfinite(r.y)):
            return {"ok": False, "reason": str(r.message), "peak_Nms": None}
        hn.extend(np.linalg.norm(r.y[6:9, :-1], axis=0))
        if np.any(np.abs(td - m.t1[s]) <= 1e-12 * m.T):  # segment end on the dense grid
            hn.append(np.linalg.norm(r.y[6:9, -1]))
        x = r.y[:, -1]
    sf = nlp.xT[0:3]
    s_end = x[0:3]
    shadow = -s_end / max(float(np.dot(s_end, s_end)), 1e-300)
    att_err = min(np.linalg.norm(s_end - sf), np.linalg.norm(shadow - sf))
    rate_err = np.linalg.norm(x[3:6] - nlp.xT[3:6]) * nlp.prob["n"]
    return {"ok": True, "peak_Nms": float(np.max(hn)) * nlp.hunit, "final_attitude_error": float(att_err),
            "final_rate_error_rad_s": float(rate_err), "fevals": fevals}


def evaluate(nlp, z):
    m = nlp.mesh
    X, U, p = nlp.unpack(z)
    hn_pts = np.linalg.norm(X[:, 6:9], axis=1)
    td = dense_times(m.T)
    Xd = np.array([m.eval_state(X, t) for t in td])
    hn_d = np.linalg.norm(Xd[:, 6:9], axis=1)
    f, eqv, inv = nlp.violation(z)
    tp = m.point_times()
    jmax = int(np.argmax(hn_pts))
    mid = m.eval_state(X, m.T / 2)
    out = {
        "objective_Nms": f * nlp.obj_unit,
        "p_Nms": p * nlp.hunit,
        "peak_nodes_Nms": float(hn_pts.max()) * nlp.hunit,
        "peak_dense_Nms": float(hn_d.max()) * nlp.hunit,
        "peak_time_s": float(tp[jmax] / nlp.prob["n"]),
        "max_eq_violation": eqv,
        "max_ineq_violation": inv,
        "sigma_mid": [float(v) for v in mid[0:3]],
        "sigma_norm_max": float(np.linalg.norm(X[:, 0:3], axis=1).max()),
        # rotation sense: most negative component of sigma along the final MRP's
        # direction (< 0: the path first turns away from sigma(T))
        "sigma_along_target_min": float((X[:, 0:3] @ (nlp.xT[0:3] / max(np.linalg.norm(nlp.xT[0:3]), 1e-300))).min()),
        "h_final_Nms": [float(v) * nlp.hunit for v in X[m.final_idx, 6:9]],
        "torque_integral_Nms": ((f - p) * nlp.hunit if nlp.prob["kind"] == "peak-momentum" else None),
    }
    pr = propagate(nlp, X, U)
    out["propagation"] = pr
    out["peak_propagated_Nms"] = pr.get("peak_Nms")
    return out


# ----------------------------------------------------------------------------
# Starts
# ----------------------------------------------------------------------------


def start_from_zpm(nlp, traj):
    n = nlp.prob["n"]
    st, ct = traj["states"], traj["controls"]
    X = np.hstack([np.array(st["sigma"]), np.array(st["omega_rad_s"]) / n, np.array(st["h_Nms"]) / nlp.hunit])
    U = np.array(ct["u_Nm"]) / nlp.uunit
    p = float(np.linalg.norm(X[:, 6:9], axis=1).max()) if nlp.has_peak else 0.0
    return nlp.pack(X, U, p)


def start_linear_mrp(nlp):
    m = nlp.mesh
    s0, sT = nlp.x0[0:3], nlp.xT[0:3]
    sdot = (sT - s0) / m.T
    X = np.zeros((m.npts, 9))
    for j, t in enumerate(m.point_times()):
        s = s0 + sdot * t
        wo = np.array(orbit_rate_body(list(s)))
        w = wo + 16 * np.array(gmat_t_vec(list(s), list(sdot))) / (1 + s @ s) ** 2
        X[j] = np.concatenate([s, w, nlp.x0[6:9]])
    U = np.zeros((m.N, 3))
    p = float(np.linalg.norm(nlp.x0[6:9])) if nlp.has_peak else 0.0
    return nlp.pack(X, U, p)


def solve_ipopt(nlp, z0):
    solver = nlp.make_solver()
    args = dict(x0=z0, lbx=nlp.lbx, ubx=nlp.ubx, lbg=nlp.lbg, ubg=nlp.ubg)
    t = time.perf_counter()
    sol = solver(**args)  # warm caches
    t_first = time.perf_counter() - t
    st1 = solver.stats()
    sol = solver(**args)  # timed (hot) solve from the same start
    st = solver.stats()
    z = np.array(sol["x"]).reshape(-1)
    # diagnostic: polish IPOPT's own answer with tol 1e-12, no bound relaxation
    tight = nlp.make_solver(tight=True)
    solt = tight(x0=z, lbx=nlp.lbx, ubx=nlp.ubx, lbg=nlp.lbg, ubg=nlp.ubg)
    stt = tight.stats()
    zt = np.array(solt["x"]).reshape(-1)
    ft, eqt, int_ = nlp.violation(zt)
    res = {
        "tight_polish": {"status": stt.get("return_status"), "iterations": int(stt.get("iter_count", -1)),
                         "objective_Nms": ft * nlp.obj_unit, "max_eq_violation": eqt, "max_ineq_violation": int_},
        "status": st.get("return_status"),
        "success": bool(st.get("success")),
        "iterations": int(st.get("iter_count", -1)),
        "hot_time_s": float(st.get("t_wall_total", float("nan"))),
        "first_solve_wall_s": t_first,
        "first_solve_status": st1.get("return_status"),
        "first_solve_iterations": int(st1.get("iter_count", -1)),
    }
    return res, z


# ----------------------------------------------------------------------------
# Driver
# ----------------------------------------------------------------------------


def run_zpm(zpm, path, out, reuse):
    traj_path = os.path.join(out, "trajectory.json")
    summ_path = out + ".summary.json"
    if not (reuse and os.path.exists(traj_path) and os.path.exists(summ_path)):
        os.makedirs(out, exist_ok=True)
        t = time.perf_counter()
        r = subprocess.run([zpm, "solve", path, "--json", "--out", out], capture_output=True, text=True)
        wall = time.perf_counter() - t
        with open(summ_path, "w") as fh:
            fh.write(r.stdout)
        with open(out + ".stderr", "w") as fh:
            fh.write(r.stderr)
        with open(out + ".rc", "w") as fh:
            fh.write(f"{r.returncode} {wall}\n")
    rc, wall = open(out + ".rc").read().split()
    summ = json.load(open(summ_path)) if os.path.getsize(summ_path) else {}
    # zpm writes no trajectory when it finds no path (exit 1).
    traj = json.load(open(traj_path)) if os.path.exists(traj_path) else None
    return int(rc), float(wall), summ, traj


def one_problem(path, args):
    name = os.path.splitext(os.path.basename(path))[0]
    rec = {"problem": name, "file": os.path.relpath(path, REPO)}
    spec = json.load(open(path))
    prob = resolve_problem(spec)
    out = os.path.join(args.work_dir, name)
    rc, wall, summ, traj = run_zpm(args.zpm, path, out, args.reuse_zpm)
    prob["momentum_limit_Nms"] = summ.get("momentum_limit_Nms")
    if traj is None:
        return no_path(rec, prob, rc, summ)
    mh = traj["solver"]["mesh_history"][-1]
    n = prob["n"]
    T = prob["duration_s"] * n
    mesh = Mesh(mh["breaks"], mh["nodes_per_segment"], T)
    sigma_T = np.array(traj["states"]["sigma"][-1], float)
    ours = {
        "exit_code": rc,
        "status": traj.get("status"),
        "objective_Nms": traj["objective"],
        "peak_nodes_Nms": traj["peak_momentum_nodes_Nms"],
        "peak_dense_Nms": traj["peak_momentum_Nms"],
        "peak_propagated_Nms": traj["verification"]["propagated_peak_momentum_Nms"],
        "verified": traj["verification"].get("passed"),
        "iterations": traj["solver"]["iterations"],
        "iterations_all": sum(m_["iterations"] for m_ in traj["solver"]["mesh_history"])
        + sum(s_["iterations"] for s_ in traj["solver"].get("starts", []) if not s_.get("chosen")),
        "time_s": traj["solver"]["time_s"],
        "final_mesh_time_s": mh.get("time_s"),
        "process_wall_s": wall,
        "mesh_N": mesh.N,
        "mesh_K": mesh.K,
        "nodes_per_segment": mesh.nps,
        "breaks": list(mesh.breaks),
        "sigma_T": list(sigma_T),
        "sigma_f_file": list(prob["sigma_f_file"]),
        "reverse_sense": bool(np.linalg.norm(sigma_T + prob["sigma_f_file"]) < np.linalg.norm(sigma_T - prob["sigma_f_file"])),
        "starts": traj["solver"].get("starts"),
    }
    rec["ours"] = ours
    tp = mesh.point_times() / n
    tz = np.array(traj["states"]["t_s"])
    if len(tz) != mesh.npts or np.max(np.abs(tz - tp)) > 1e-6 * prob["duration_s"]:
        raise RuntimeError(f"zpm's state times do not match its final mesh ({len(tz)} vs {mesh.npts} points)")
    t = time.perf_counter()
    nlp = Nlp(prob, mesh, sigma_T)
    rec["nlp"] = {"variables": int(nlp.w.shape[0]), "constraints": int(nlp.g.shape[0]),
                  "equalities": nlp.n_eq, "build_s": time.perf_counter() - t,
                  "epsilon": nlp.eps, "J_ref": prob["jref"], "n_rad_s": n}
    # zpm's own point inside the peer NLP: same transcription?
    za = start_from_zpm(nlp, traj)
    f, eqv, inv = nlp.violation(za)
    rec["ours"]["in_peer_nlp"] = {"objective_Nms": f * nlp.obj_unit, "max_eq_violation": eqv,
                                  "max_ineq_violation": inv}
    rec["ipopt"] = {}
    try:  # diagnostic: does IPOPT, warm-started, stay at zpm's point?
        ws = nlp.make_solver(warm=True)
        sol = ws(x0=za, lbx=nlp.lbx, ubx=nlp.ubx, lbg=nlp.lbg, ubg=nlp.ubg)
        st = ws.stats()
        zw = np.array(sol["x"]).reshape(-1)
        fw, eqw, inw = nlp.violation(zw)
        Xw = nlp.unpack(zw)[0]
        rec["ipopt_diagnostics"] = {"warm_from_zpm": {
            "status": st.get("return_status"), "iterations": int(st.get("iter_count", -1)),
            "objective_Nms": fw * nlp.obj_unit, "peak_nodes_Nms": float(np.linalg.norm(Xw[:, 6:9], axis=1).max()) * nlp.hunit,
            "max_eq_violation": eqw, "max_ineq_violation": inw,
            "max_change_from_zpm": float(np.abs(zw - za).max()), "wall_s": float(st.get("t_wall_total", float("nan")))}}
    except Exception as exc:
        rec["ipopt_diagnostics"] = {"warm_from_zpm": {"status": f"error: {exc}"}}
    for label, z0 in (("zpm_start", za), ("linear_mrp_start", None)):
        try:
            if z0 is None:
                z0 = start_linear_mrp(nlp)
            res, z = solve_ipopt(nlp, z0)
            res.update(evaluate(nlp, z))
            sol_path = os.path.join(out, f"ipopt_{label}.json")
            X, U, p = nlp.unpack(z)
            json.dump({"t_s": list(mesh.point_times() / n), "sigma": X[:, 0:3].tolist(),
                       "omega_rad_s": (X[:, 3:6] * n).tolist(), "h_Nms": (X[:, 6:9] * nlp.hunit).tolist(),
                       "u_Nm": (U * nlp.uunit).tolist(), "p_Nms": p * nlp.hunit}, open(sol_path, "w"))
            res["solution_file"] = sol_path
        except Exception as exc:  # reported, never a crash
            res = {"status": f"error: {type(exc).__name__}: {exc}", "success": False,
                   "traceback": traceback.format_exc()}
        rec["ipopt"][label] = res
    return rec


def no_path(rec, prob, rc, summ):
    """zpm found no path: does IPOPT find one on zpm's last mesh, from the
    linear-MRP start (the file's final attitude, the direct sense)?"""
    solver = summ.get("solver") or {}
    history = solver.get("mesh_history") or []
    if not history:
        raise RuntimeError(f"zpm exited {rc} with neither a trajectory nor a mesh history")
    mh = history[-1]
    n = prob["n"]
    mesh = Mesh(mh["breaks"], mh["nodes_per_segment"], prob["duration_s"] * n)
    rec["no_path"] = True
    rec["ours"] = {
        "exit_code": rc,
        "status": summ.get("status"),
        "sqp_status": summ.get("sqp_status"),
        "iterations": solver.get("iterations"),
        "feasibility": (solver.get("residuals") or {}).get("feasibility"),
        "mesh_N": mesh.N,
        "mesh_K": mesh.K,
    }
    nlp = Nlp(prob, mesh, np.array(prob["sigma_f_file"], float))
    try:
        res, z = solve_ipopt(nlp, start_linear_mrp(nlp))
        _, eq, ineq = nlp.violation(z)
        res.update({"max_eq_violation": eq, "max_ineq_violation": ineq})
    except Exception as exc:  # reported, never a crash
        res = {"status": f"error: {type(exc).__name__}: {exc}", "success": False,
               "traceback": traceback.format_exc()}
    rec["ipopt"] = {"linear_mrp_start": res}
    return rec


def fmt(v, spec=".2f"):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return format(v, spec)


def write_md(records, path, argv):
    L = []
    L.append("# Peer cross-check: zpm vs CasADi + IPOPT on zpm's final LG mesh\n")
    L.append(f"Generated by `bench/peer/peer_check.py` ({time.strftime('%Y-%m-%d %H:%M:%S')}); "
             f"casadi {ca.__version__}, numpy {np.__version__}. Command: `{' '.join(argv)}`.\n")
    L.append("Peaks in N·m·s; objectives in their kind's SI unit (N·m·s for peak-momentum, "
             "N²·m²·s for torque-energy and peak-squared-energy, N²·m²·s³ for momentum-energy; "
             "docs/problem-file.md). Files that set a key the peer does not model are listed as not compared. IPOPT: tol 1e-8, MUMPS, otherwise default options. "
             "Start a = zpm's solution, b = linear MRP interpolation. "
             "`t_ipopt` = IPOPT wall time of the second (hot) solve from start a / b; "
             "`t_zpm` = zpm's `solver.time_s` (all starts, all meshes). "
             "`Δobj` = (ours − ipopt)/ipopt; a positive value means IPOPT found a lower objective.\n")
    L.append("| problem | N/K | obj zpm | obj a | obj b | Δobj a | Δobj b | status a / b | it zpm | it a / b | tight a / b | warm a |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in records:
        if "error" in r:
            L.append(f"| {r['problem']} | – | error: {r['error'][:60]} |||||||")
            continue
        if r.get("no_path"):
            L.append(f"| {r['problem']} | {r['ours']['mesh_N']}/{r['ours']['mesh_K']} | "
                     f"no path ({r['ours']['status']}) ||||||||| ")
            continue
        o, a, b = r["ours"], r["ipopt"]["zpm_start"], r["ipopt"]["linear_mrp_start"]
        da = (o["objective_Nms"] - a["objective_Nms"]) / a["objective_Nms"] if "objective_Nms" in a else None
        db = (o["objective_Nms"] - b["objective_Nms"]) / b["objective_Nms"] if "objective_Nms" in b else None
        L.append(f"| {r['problem']} | {o['mesh_N']}/{o['mesh_K']} | {fmt(o['objective_Nms'], '.3f')} | "
                 f"{fmt(a.get('objective_Nms'), '.3f')} | {fmt(b.get('objective_Nms'), '.3f')} | "
                 f"{fmt(da, '+.2e')} | {fmt(db, '+.2e')} | {short(a['status'])} / {short(b['status'])} | "
                 f"{o['iterations']} ({o['iterations_all']}) | {a.get('iterations', '–')} / {b.get('iterations', '–')} | "
                 f"{fmt(a.get('tight_polish', {}).get('objective_Nms'), '.4f')} / "
                 f"{fmt(b.get('tight_polish', {}).get('objective_Nms'), '.4f')} | "
                 f"{fmt(r.get('ipopt_diagnostics', {}).get('warm_from_zpm', {}).get('objective_Nms'), '.4f')} "
                 f"({short(r.get('ipopt_diagnostics', {}).get('warm_from_zpm', {}).get('status'))}) |")
    L.append("\n`it zpm`: final mesh iterations (all SQP iterations of all starts and meshes). "
             "`tight`: diagnostic only, IPOPT's answer re-solved with tol 1e-12 and bound_relax_factor 0 "
             "(default IPOPT at tol 1e-8 stops ~1e-7 relative from the optimum and relaxes bounds by 1e-8); "
             "`warm a`: diagnostic only, IPOPT from zpm's point with a primal warm start "
             "(mu_init 1e-9, monotone, bound pushes 1e-9), i.e. whether zpm's point is a KKT point IPOPT accepts. "
             "`ours.in_peer_nlp` in the JSON is zpm's point evaluated by this NLP.\n")
    L.append("## Peaks |h| (N·m·s): state points / dense grid / propagated\n")
    L.append("| problem | zpm | IPOPT a | IPOPT b | peak time a / b (s) |")
    L.append("|---|---|---|---|---|")
    for r in records:
        if "error" in r or r.get("no_path"):
            continue
        o, a, b = r["ours"], r["ipopt"]["zpm_start"], r["ipopt"]["linear_mrp_start"]
        trip = lambda d: f"{fmt(d.get('peak_nodes_Nms'))} / {fmt(d.get('peak_dense_Nms'))} / {fmt(d.get('peak_propagated_Nms'))}"
        L.append(f"| {r['problem']} | {trip(o)} | {trip(a)} | {trip(b)} | "
                 f"{fmt(a.get('peak_time_s'), '.0f')} / {fmt(b.get('peak_time_s'), '.0f')} |")
    L.append("\n## Times (s)\n")
    L.append("| problem | t_zpm | zpm final mesh | t_ipopt a | t_ipopt b | t_zpm/t_ipopt a | t_zpm/t_ipopt b | zpm defect in peer NLP |")
    L.append("|---|---|---|---|---|---|---|---|")
    for r in records:
        if "error" in r or r.get("no_path"):
            continue
        o, a, b = r["ours"], r["ipopt"]["zpm_start"], r["ipopt"]["linear_mrp_start"]
        ra = o["time_s"] / a["hot_time_s"] if a.get("hot_time_s") else None
        rb = o["time_s"] / b["hot_time_s"] if b.get("hot_time_s") else None
        L.append(f"| {r['problem']} | {fmt(o['time_s'], '.3f')} | {fmt(o['final_mesh_time_s'], '.3f')} | "
                 f"{fmt(a.get('hot_time_s'), '.3f')} | {fmt(b.get('hot_time_s'), '.3f')} | {fmt(ra)} | {fmt(rb)} | "
                 f"{o['in_peer_nlp']['max_eq_violation']:.1e} |")
    flagged = []
    for r in records:
        if "error" in r or r.get("no_path"):
            continue
        for lab in ("zpm_start", "linear_mrp_start"):
            d = r["ipopt"][lab]
            if d.get("success") and "objective_Nms" in d:
                rel = (r["ours"]["objective_Nms"] - d["objective_Nms"]) / d["objective_Nms"]
                if rel > OBJ_FLAG_REL:
                    flagged.append((r["problem"], lab, rel, d))
    L.append("\n## Files on which zpm found no path\n")
    nopath = [r for r in records if r.get("no_path")]
    if not nopath:
        L.append("None.")
    else:
        L.append("IPOPT on zpm's last mesh from the linear-MRP start; a feasible IPOPT answer "
                 "(status ok, violations at IPOPT's tolerance) would be a path zpm missed.\n")
        L.append("| problem | zpm status (exit) | zpm SQP iterations, feasibility | IPOPT status | IPOPT iterations | IPOPT max eq / ineq violation |")
        L.append("|---|---|---|---|---|---|")
        for r in nopath:
            o, b = r["ours"], r["ipopt"]["linear_mrp_start"]
            L.append(f"| {r['problem']} | {o['status']} ({o['exit_code']}) | {o['iterations']}, {fmt(o['feasibility'], '.2e')} | "
                     f"{short(b['status'])} | {b.get('iterations', '–')} | "
                     f"{fmt(b.get('max_eq_violation'), '.2e')} / {fmt(b.get('max_ineq_violation'), '.2e')} |")
    L.append("\n## IPOPT lower than zpm by more than 0.05 %\n")
    if not flagged:
        L.append("None.")
    for pname, lab, rel, d in flagged:
        L.append(f"- {pname}, {lab}: IPOPT {d['objective_Nms']:.3f} vs zpm, Δ = {rel:+.3e}; "
                 f"peak at t = {d['peak_time_s']:.0f} s, σ(T/2) = {[round(v, 4) for v in d['sigma_mid']]}, "
                 f"min σ·σ_T/|σ_T| = {d['sigma_along_target_min']:.3f}")
    L.append("")
    open(path, "w").write("\n".join(L))


def short(s):
    s = str(s)
    return {"Solve_Succeeded": "ok", "Solved_To_Acceptable_Level": "acceptable"}.get(s, s)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("zpm", nargs="?", default="target/release/zpm", help="zpm binary (default target/release/zpm)")
    ap.add_argument("problems", nargs="*", help="problem files (default: problems/*.json of the repository)")
    ap.add_argument("--work-dir", default="/tmp/peerout", help="zpm outputs and IPOPT solutions (default /tmp/peerout)")
    ap.add_argument("--out-dir", default=HERE, help="where last_run.md/json go (default: this directory)")
    ap.add_argument("--reuse-zpm", action="store_true", help="reuse zpm outputs already in --work-dir")
    args = ap.parse_args(argv)
    args.zpm = os.path.abspath(args.zpm)
    files = args.problems or sorted(glob.glob(os.path.join(REPO, "problems", "*.json")))
    os.makedirs(args.work_dir, exist_ok=True)
    os.makedirs(args.out_dir, exist_ok=True)
    records = []
    for path in files:
        path = os.path.abspath(path)
        t = time.perf_counter()
        try:
            rec = one_problem(path, args)
        except NotModelled as exc:
            rec = {"problem": os.path.splitext(os.path.basename(path))[0], "error": f"not compared: {exc}"}
        except Exception as exc:
            rec = {"problem": os.path.splitext(os.path.basename(path))[0], "error": f"{type(exc).__name__}: {exc}",
                   "traceback": traceback.format_exc()}
        rec["wall_s"] = time.perf_counter() - t
        records.append(rec)
        if "error" in rec:
            print(f"{rec['problem']}: ERROR {rec['error']}", flush=True)
        elif rec.get("no_path"):
            b = rec["ipopt"]["linear_mrp_start"]
            print(f"{rec['problem']}: zpm no path ({rec['ours']['status']})  ipopt b {b['status']} "
                  f"violation {b.get('max_eq_violation', float('nan')):.2e} / {b.get('max_ineq_violation', float('nan')):.2e}  "
                  f"[{rec['wall_s']:.1f} s]", flush=True)
        else:
            a, b = rec["ipopt"]["zpm_start"], rec["ipopt"]["linear_mrp_start"]
            print(f"{rec['problem']}: zpm {rec['ours']['objective_Nms']:.4f}  "
                  f"ipopt a {a.get('objective_Nms', float('nan')):.4f} ({a['status']})  "
                  f"b {b.get('objective_Nms', float('nan')):.4f} ({b['status']})  [{rec['wall_s']:.1f} s]", flush=True)
    meta = {"generated": time.strftime("%Y-%m-%d %H:%M:%S"), "casadi": ca.__version__, "numpy": np.__version__,
            "zpm": args.zpm, "argv": sys.argv}
    with open(os.path.join(args.out_dir, "last_run.json"), "w") as fh:
        json.dump({"meta": meta, "problems": records}, fh, indent=1, default=float)
    write_md(records, os.path.join(args.out_dir, "last_run.md"), sys.argv)


if __name__ == "__main__":
    main()
