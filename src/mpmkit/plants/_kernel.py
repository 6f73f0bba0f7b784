"""The 2013 circuit's equations, compiled: flows, dx/dt, RK4 steps and the measurements.

One implementation of le Roux et al. (2013), eqs. 1–26, used both by the readable API
(`Mill2013.rhs`, `Mill2013.outputs`, the steady state) and by the fast closed loop. The
functions take the parameters as one float array in the order of `PARAMETER_NAMES`
(`Mill2013Parameters.vector`), so numba compiles them once for every ore, liner and feed.

numba compiles on first use (a few seconds) and caches the machine code beside this file.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mpmkit.plants._layout import PARAMETER_NAMES

__all__ = ["PARAMETER_NAMES", "flows", "measure", "rhs", "rk4"]

(
    D_S, D_B, A_F, A_R, V_MILL, V_PMAX, P_MAX, D_PV, D_PS, CHI_P, PHI_PMAX, E_SV, V_V, PHI_R,
    PHI_F, A_PHIF, PHI_B, SPEED, A_P, A_SU, C1, C2, C3, C4, E_C, SVOL_MAX, POWER_FACTOR,
) = range(len(PARAMETER_NAMES))  # fmt: skip

_TINY = 1e-12


@njit(cache=True)
def flows(x, u, p):
    """The circuit's flows (m³/h), power (kW), rheology and fill at states ``x`` and
    inputs ``u`` = (MIW, MFS, MFB, SFW, CFF), in this order: φ, J_T, P, RC, BC, FP,
    V_mwo, V_mso, V_mfo, V_swo, V_sso, V_sfo, V_cwu, V_cfu, V_csu, V_ccu, SVOL, CFD."""
    xmw, xms, xmf, xmr, xmb, xsw, xss, xsf = x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7]
    cff = u[4]
    phi = math.sqrt(max(0.0, 1.0 - (1.0 / p[E_SV] - 1.0) * xms / max(xmw, _TINY)))
    phi = min(phi, 1.0)
    load = min(max(xmw + xms + xmr + xmb, 0.0), p[V_MILL])
    jt = load / p[V_MILL]
    zx = load / (p[V_PMAX] * p[V_MILL]) - 1.0
    zr = phi / p[PHI_PMAX] - 1.0
    power = (
        p[P_MAX]
        * p[SPEED] ** p[A_P]
        * (1.0 - p[D_PV] * zx**2 - 2.0 * p[CHI_P] * p[D_PV] * p[D_PS] * zx * zr - p[D_PS] * zr**2)
    )
    power = min(max(power, 0.0), p[P_MAX])
    breaking = power * p[POWER_FACTOR]
    rc = breaking * phi * xmr / (p[D_S] * p[PHI_R] * max(xmr + xms, _TINY))
    bc = breaking * phi * xmb / (p[PHI_B] * max(p[D_S] * (xmr + xms) + p[D_B] * xmb, _TINY))
    fp = breaking / (p[D_S] * p[PHI_F] * (1.0 + p[A_PHIF] * (jt - p[V_PMAX])))
    q = p[V_V] * phi * xmw / max(xmw + xms, _TINY)
    svol = min(max(xsw + xss, 1e-9), p[SVOL_MAX])
    vswo, vsso, vsfo = cff * xsw / svol, cff * xss / svol, cff * xsf / svol
    fi = vsso / max(cff, _TINY)
    pi = vsfo / max(vsso, _TINY)
    vccu = (
        (vsso - vsfo)
        * (1.0 - p[C1] * math.exp(-cff / p[E_C]))
        * (1.0 - (fi / p[C2]) ** p[C3])
        * (1.0 - pi ** p[C4])
    )
    fu = 0.6 - (0.6 - fi) * math.exp(-vccu / (p[A_SU] * p[E_C]))
    k = vccu * (1.0 - fu) / (fu * vswo + fu * vsfo - vsfo)
    vcwu, vcfu = k * vswo, k * vsfo
    cfd = (xsw + p[D_S] * xss) / svol
    return (
        phi, jt, power, rc, bc, fp, q * xmw, q * xms, q * xmf, vswo, vsso, vsfo,
        vcwu, vcfu, vccu + vcfu, vccu, xsw + xss, cfd,
    )  # fmt: skip


@njit(cache=True)
def rhs(x, u, p):
    """dx/dt, m³/h: the mass balances of the mill and the sump (eqs. 1–5 and 16–18)."""
    f = flows(x, u, p)
    rc, bc, fp = f[3], f[4], f[5]
    vmwo, vmso, vmfo, vswo, vsso, vsfo = f[6], f[7], f[8], f[9], f[10], f[11]
    vcwu, vcfu, vcsu = f[12], f[13], f[14]
    feed = u[1] / p[D_S]
    out = np.empty(8)
    out[0] = u[0] + vcwu - vmwo
    out[1] = feed * (1.0 - p[A_R]) + vcsu - vmso + rc
    out[2] = feed * p[A_F] + vcfu - vmfo + fp
    out[3] = feed * p[A_R] - rc
    out[4] = u[2] / p[D_B] - bc
    out[5] = vmwo - vswo + u[3]
    out[6] = vmso - vsso
    out[7] = vmfo - vsfo
    return out


@njit(cache=True)
def rk4(x, u, p, h, substeps):
    """The state after ``h`` hours with ``u`` held, by ``substeps`` classical RK4 steps."""
    dt = h / substeps
    x = x.copy()
    for _ in range(substeps):
        k1 = rhs(x, u, p)
        k2 = rhs(x + 0.5 * dt * k1, u, p)
        k3 = rhs(x + 0.5 * dt * k2, u, p)
        k4 = rhs(x + dt * k3, u, p)
        x = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


@njit(cache=True)
def measure(x, u, p):
    """(PSE, JT, SVOL, P, CFD): product fines fraction, fill fraction, sump volume m³,
    mill power kW, cyclone feed density t/m³."""
    f = flows(x, u, p)
    vsso, vsfo, vcfu, vcsu = f[10], f[11], f[13], f[14]
    pse = (vsfo - vcfu) / (vsso - vcsu)
    return pse, f[1], f[16], f[2], f[17]
