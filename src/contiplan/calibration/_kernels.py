"""Compiled kernels of the quasi-static tendon model: row-by-row equilibrium, tip chain."""

from __future__ import annotations

import numpy as np
from numba import njit

from contiplan.kinematics.pcc import chain_step_kernel

# Newton iterations per row; a 3-segment, 9-tendon row converges in 2-6.
_MAX_NEWTON = 60


@njit(cache=True)
def _energy(u, G, K, b, width, rest):
    """Energy of bending ``u`` (2n,): backbone, friction element at ``rest``, tendons past ``b``."""
    e = 0.0
    for r in range(u.shape[0]):
        e += 0.5 * K[r] * u[r] * u[r]
    for h in range(width.shape[0]):
        dx, dy = u[2 * h] - rest[2 * h], u[2 * h + 1] - rest[2 * h + 1]
        gap = np.sqrt(dx * dx + dy * dy)
        k = K[2 * h]
        if gap <= width[h]:
            e += 0.5 * k * gap * gap
        else:
            e += k * width[h] * (gap - 0.5 * width[h])
    for j in range(G.shape[0]):
        s = -b[j]
        for r in range(u.shape[0]):
            s += G[j, r] * u[r]
        if s > 0.0:
            e += 0.5 * s * s
    return e


@njit(cache=True)
def equilibrium_kernel(G, K, b, width, out):
    """Quasi-static bending of every row, in order (hysteresis makes it depend on the past).

    Each segment's backbone is a spring ``K_h`` in parallel with a friction element (a spring
    ``K_h`` in series with a slider that gives way at the bending gap ``width_h``). Row by row,
    ``u = argmin 1/2 u.K.u + sum_h K_h huber_w(|u_h - r_h|) + 1/2 sum_j max(0, G_j u - b_j)^2``
    (the slider's position ``r`` minimised out, straight at the first row), then ``r_h`` moves
    the least that brings it within ``width_h`` of ``u_h``. ``width = 0`` is the plain spring.

    Args:
        G: (a, 2n) tendon path-length change per unit bending (mm/rad); row j is tendon j.
        K: (2n,) spring stiffness per bending component, in units of the tendon stiffness
            (mm^2); positive.
        b: (m, a) free (unstretched) length change of each tendon, mm.
        width: (n,) slider gap of each segment, rad (0: no hysteresis).
        out: (m, 2n) bending vectors ``theta_h (cos phi_h, sin phi_h)``, written.

    The energy is convex and C1 with a piecewise smooth gradient, so semi-smooth Newton with
    a backtracking line search converges to its unique minimum; each row starts at the last.
    """
    m = b.shape[0]
    a, dim = G.shape
    u = np.zeros(dim)
    rest = np.zeros(dim)
    H = np.empty((dim, dim))
    g = np.empty(dim)
    for row in range(m):
        bj = b[row]
        for _ in range(_MAX_NEWTON):
            for p in range(dim):
                g[p] = K[p] * u[p]
                for q in range(dim):
                    H[p, q] = 0.0
                H[p, p] = K[p]
            for h in range(width.shape[0]):
                dx, dy = u[2 * h] - rest[2 * h], u[2 * h + 1] - rest[2 * h + 1]
                gap = np.sqrt(dx * dx + dy * dy)
                k = K[2 * h]
                x, y = 2 * h, 2 * h + 1
                if gap <= width[h]:
                    g[x] += k * dx
                    g[y] += k * dy
                    H[x, x] += k
                    H[y, y] += k
                else:
                    scale = k * width[h] / gap
                    g[x] += scale * dx
                    g[y] += scale * dy
                    ux, uy = dx / gap, dy / gap
                    H[x, x] += scale * (1.0 - ux * ux)
                    H[y, y] += scale * (1.0 - uy * uy)
                    H[x, y] -= scale * ux * uy
                    H[y, x] -= scale * ux * uy
            for j in range(a):
                s = -bj[j]
                for r in range(dim):
                    s += G[j, r] * u[r]
                if s > 0.0:
                    for p in range(dim):
                        g[p] += s * G[j, p]
                        for q in range(dim):
                            H[p, q] += G[j, p] * G[j, q]
            norm = 0.0
            for p in range(dim):
                norm += g[p] * g[p]
            if norm < 1e-26:
                break
            step = np.linalg.solve(H, -g)
            slope = 0.0
            for p in range(dim):
                slope += g[p] * step[p]
            e0 = _energy(u, G, K, bj, width, rest)
            alpha = 1.0
            trial = u + step
            while (
                _energy(trial, G, K, bj, width, rest) > e0 + 1e-4 * alpha * slope and alpha > 1e-8
            ):
                alpha *= 0.5
                trial = u + alpha * step
            u = trial
            if alpha * np.sqrt(norm) < 1e-14:
                break
        out[row] = u
        for h in range(width.shape[0]):
            dx, dy = rest[2 * h] - u[2 * h], rest[2 * h + 1] - u[2 * h + 1]
            gap = np.sqrt(dx * dx + dy * dy)
            if gap > width[h]:
                shrink = width[h] / gap
                rest[2 * h] = u[2 * h] + dx * shrink
                rest[2 * h + 1] = u[2 * h + 1] + dy * shrink


@njit(cache=True)
def chain_tips_kernel(lengths, phis, thetas, marker, joints_out, tips_out):
    """Joint points (m, n+1, 3) and marker points (m, 3) of PCC chains, base at the origin.

    ``lengths``, ``phis``, ``thetas``: (m, n) per row; ``marker``: (3,) in the tip frame.
    """
    m, n = lengths.shape
    rotation = np.empty((3, 3))
    origin = np.empty(3)
    next_r = np.empty((3, 3))
    next_p = np.empty(3)
    for row in range(m):
        rotation[:, :] = 0.0
        for k in range(3):
            rotation[k, k] = 1.0
        origin[:] = 0.0
        joints_out[row, 0, :] = 0.0
        for i in range(n):
            chain_step_kernel(
                rotation, origin, lengths[row, i], phis[row, i], thetas[row, i], next_r, next_p
            )
            rotation[:, :] = next_r
            origin[:] = next_p
            joints_out[row, i + 1, :] = origin
        for k in range(3):
            acc = origin[k]
            for c in range(3):
                acc += rotation[k, c] * marker[c]
            tips_out[row, k] = acc
