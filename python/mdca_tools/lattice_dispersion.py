"""Bloch-wave dispersion of the simple-cubic MCA lattice (docs/theory.md §2.4, §3, §4.5)
and the lattice-dispersed shape of a pulse, for deriving test tolerances.

Linearised interior law for identical automata (spacing d, S = d^2, q = d/2,
m = rho d^3), per bond j of i along the unit vector n:
    normal      F = (2 G S/d) n n.(u_j - u_i)
    tangential  F = (2 G S/d) [ (u_j - u_i)_perp - (d/2)(th~_i + th~_j) x n ]
    many-body   F = S lambda (ev_i + ev_j)/2 n,  ev_i = (1/2d) sum_j n.(u_j - u_i)
    moment      M = (d/2) n x F_tangential - S d [c_t P_n + c_b (1 - P_n)](th_i - th_j)
with th~ = 0 (mode none), th (independent: own rotation, Euler equation with J),
or Omega = (1/4d) sum_j n x (u_j - u_i) (averaged, no moments). A plane wave
(U, Th) exp(i(k.x - w t)) gives w^2 M x = K(k) x with K Hermitian.
"""

import math

import numpy as np
from scipy.linalg import eigh

_AXES = np.eye(3)


def _cross_matrix(n):
    """[n]_x with [n]_x v = n x v."""
    return np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])


def sc_stiffness(k, d, G, lam, mode, c_t=None, c_b=None, conservative=True):
    """Stiffness matrix K(k) per automaton (3x3 for none/averaged, 6x6 with the
    rotations for independent) so that w^2 m U = (K x)_U, w^2 J Th = (K x)_Th.
    averaged: `conservative` adds the Omega-reaction of mdca's default law (the
    gradient of the shear energy through Omega, docs/physics-notes.md); False is
    the paper's law of docs/theory.md §4.5."""
    c_t = G if c_t is None else c_t
    c_b = G if c_b is None else c_b
    S = d * d
    k = np.asarray(k, dtype=float)
    rot = mode == "independent"
    nd = 6 if rot else 3
    K = np.zeros((nd, nd), dtype=complex)
    sin_k = np.sin(k * d)
    # averaged mode: Omega = A U with A = (i/2d) sum_a sin(k_a d) [e_a]_x
    A = sum((0.5j / d) * sin_k[a] * _cross_matrix(_AXES[a]) for a in range(3))
    # averaged, conservative: moment of the tangential forces on i (per U), and the
    # sum over bonds of (1 + e) d [n]_x, which maps W = M/(4 d^2) to the reaction force
    moment_u = np.zeros((3, 3), dtype=complex)
    spread = np.zeros((3, 3), dtype=complex)
    for a in range(3):
        for sign in (1.0, -1.0):
            n = sign * _AXES[a]
            e = np.exp(1j * k.dot(n) * d)
            Pn = np.outer(n, n)
            Pt = np.eye(3) - Pn
            N = _cross_matrix(n)
            # force on i, F = Fu U + Fth Th (linear in the wave amplitudes)
            Fu = (2 * G * S / d) * (e - 1.0) * (Pn + Pt)
            Fth = np.zeros((3, 3), dtype=complex)
            tang = -(2 * G * S / d) * (d / 2) * (1.0 + e)  # multiplies (th~ x n) = -[n]_x th~
            if mode == "independent":
                Fth += tang * (-N)
            elif mode == "averaged":
                Fu = Fu + tang * (-N) @ A
                tangential = (2 * G * S / d) * (e - 1.0) * Pt + tang * (-N) @ A
                moment_u += (d / 2) * N @ tangential
                spread += (1.0 + e) * d * N
            elif mode != "none":
                raise ValueError(f"unknown rotation mode {mode!r}")
            K[:3, :3] -= Fu
            if rot:
                K[:3, 3:] -= Fth
                # moment of the tangential force plus the relative-rotation moment
                Mu = (d / 2) * N @ ((2 * G * S / d) * (e - 1.0) * Pt)
                Mth = (d / 2) * N @ (tang * (-N))
                Mth = Mth - S * d * (c_t * Pn + c_b * Pt) * (1.0 - e)
                K[3:, :3] -= Mu
                K[3:, 3:] -= Mth
    if mode == "averaged" and conservative:
        # force on i: -sum_b (W_i + W_j) x r_b = sum_b (1 + e) d [n]_x W, W = M/(4 d^2)
        K[:3, :3] -= spread @ moment_u / (4 * d * d)
    K[:3, :3] += (S * lam / d) * np.outer(sin_k, sin_k)
    return K


def sc_branch(direction, polarization, s, d, rho, G, lam, mode, inertia=None, **kw):
    """Angular frequency w(s) of the branch polarised closest to `polarization`
    for wave vectors k = (s/d) * direction (s = |k| d). inertia = J/(m d^2)
    (default 1/6: cube)."""
    n = np.asarray(direction, float) / np.linalg.norm(direction)
    pol = np.asarray(polarization, float) / np.linalg.norm(polarization)
    m = rho * d**3
    J = m * d * d * (1.0 / 6.0 if inertia is None else inertia)
    out = []
    for si in np.atleast_1d(s):
        K = sc_stiffness(si / d * n, d, G, lam, mode, **kw)
        M = np.diag([m] * 3 + [J] * (K.shape[0] - 3))
        w2, vec = eigh(K, M)
        # vectors are M-normalised: sqrt(m)|pol.U| is the share of the mode in the
        # wanted translation (optical modes are mostly rotation and score low)
        overlap = np.abs(pol @ vec[:3, :])
        out.append(math.sqrt(max(w2[int(np.argmax(overlap))], 0.0)))
    return np.array(out)


def sine_dome_spectrum(w, T, F0=1.0):
    """F^(w) = int F(t) exp(-i w t) dt for F = F0 sin(pi t/T) on [0, T]."""
    w = np.asarray(w, dtype=float)
    w0 = math.pi / T
    den = w0 * w0 - w * w
    near = np.abs(den) < 1e-9 * w0 * w0
    safe = np.where(near, 1.0, den)
    val = F0 * w0 * (1.0 + np.exp(-1j * w * T)) / safe
    return np.where(near, -0.5j * F0 * T, val)  # the limit at w = w0


def _cut_branch(s, w):
    """The branch up to its first frequency maximum (no propagation above)."""
    s, w = np.asarray(s, float), np.asarray(w, float)
    falls = np.flatnonzero(np.diff(w) <= 0)
    top = falls[0] if len(falls) else len(w) - 1
    return s[: top + 1], w[: top + 1]


def _spectral_weights(T, s, w, d):
    """k grid and the weights F^(w) (dw/dk) x trapezoid of the pulse integral."""
    s, w = _cut_branch(s, w)
    k = s / d
    q = np.gradient(k)
    q[[0, -1]] *= 0.5  # trapezoid: half steps at the ends (np.gradient gives full ones)
    return k, w, sine_dome_spectrum(w, T) * np.gradient(w, k) * q


def dispersed_pulse(r, t, T, s, w, d):
    """1-D far-field profile of a unit sine dome (duration T) radiated through a
    branch w(s), k = s/d, at radii r and times t (broadcast against each other):
    u(r, t) = (1/pi) Re int_0^kmax F^(w) exp(i(w t - k r)) (dw/dk) dk."""
    k, w, a = _spectral_weights(T, s, w, d)
    r, t = np.broadcast_arrays(np.asarray(r, float), np.asarray(t, float))
    ph = np.exp(1j * (np.outer(t.ravel(), w) - np.outer(r.ravel(), k)))
    return ((ph @ a).real / math.pi).reshape(r.shape)


def dispersed_source(r, tau, T, s, w, d):
    """The sine dome as it arrives at distance r, against the retarded time
    tau = t - r/c0 (c0 the long-wave speed of the branch); equals the dome for a
    non-dispersive branch."""
    k, wc, a = _spectral_weights(T, s, w, d)
    c0 = w[0] / (s[0] / d)
    # exp(i(w t - k r)) with t = tau + r/c0 factorises into exp(i w tau) exp(i (w/c0 - k) r)
    ph = np.exp(1j * np.outer(np.asarray(tau, float), wc))
    return (ph @ (a * np.exp(1j * (wc / c0 - k) * r))).real / math.pi


def dispersed_peak_radius(t, T, s, w, d, r_guess):
    """Radius of the maximum of dispersed_pulse near r_guess (search +-1.5 pulse widths)."""
    c0 = w[0] / (s[0] / d)  # long-wave speed (s[0] is small)
    r = np.linspace(r_guess - 1.5 * c0 * T, r_guess + 1.5 * c0 * T, 3001)
    u = dispersed_pulse(r, t, T, s, w, d)
    i = int(np.argmax(u))
    if 0 < i < len(r) - 1:  # parabola through the three top samples
        y0, y1, y2 = u[i - 1 : i + 2]
        return r[i] + 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2) * (r[1] - r[0])
    return r[i]



def sc_surface_branch(s, d, rho, G, lam, mode, layers=None, inertia=None, top_uz=False,
                      direction=(1.0, 0.0), surface="paper", c_t=None, c_b=None):
    """Rayleigh branch w(s) of the sc MCA half-space: free surface z = 0, wave
    vector k = s/d along x. A slab of automata with its bottom clamped (so that
    only the top carries a surface wave), thick enough for the wave (default
    60 + 12 pi/s layers, four wavelengths); surface automata keep the interior
    law with their missing bonds left out, also in ev = (1/2d) sum n.du, as mdca
    does. Returns the lowest eigenfrequency at each s (for mode none there is
    no Rayleigh wave and this is the slowest bulk-like mode); with top_uz also
    |phi_z|^2 of the surface automaton in the mass-normalised mode (phi^H M phi
    = 1), which sets how strongly a vertical force on the surface excites the
    mode and how much of it a surface receiver sees.

    surface="completed" (an experiment, not in mdca yet): the surface automaton's
    missing upper half-bond is replaced by a copy of its lower one, i.e. its ev
    counts the lower bond twice and that bond's energy (pair and relative-rotation
    parts) is 1.5 times the interior one. This is energy-consistent and makes the
    homogeneous plane-stress state exactly traction-free."""
    from scipy.linalg import eig_banded, solve_banded

    if mode not in ("none", "independent"):
        raise ValueError("surface branch implemented for modes none and independent")
    rot = mode == "independent"
    nd = 6 if rot else 3
    c_t = G if c_t is None else c_t
    c_b = G if c_b is None else c_b
    S = d * d
    m = rho * d**3
    J = m * d * d * (1.0 / 6.0 if inertia is None else inertia)
    inv_sqrt_mass = 1.0 / np.sqrt(np.array([m] * 3 + ([J] * 3 if rot else [])))
    out = []
    for si in np.atleast_1d(s):
        L = int(layers or 60 + 12 * math.pi / si)
        cx, cy = np.asarray(direction, float) / np.hypot(*direction)
        ex, ey = np.exp(1j * si * cx), np.exp(1j * si * cy)
        # (unit vector, Bloch phase, layer offset): -z points to the surface
        bonds = [(_AXES[0], ex, 0), (-_AXES[0], 1 / ex, 0), (_AXES[1], ey, 0),
                 (-_AXES[1], 1 / ey, 0), (_AXES[2], 1.0, 1), (-_AXES[2], 1.0, -1)]
        has = {0: np.ones(L), 1: np.ones(L), -1: np.r_[0.0, np.ones(L - 1)]}
        if surface not in ("paper", "completed"):
            raise ValueError(f"unknown surface treatment {surface!r}")
        twice, stiff = (2.0, 1.5) if surface == "completed" else (1.0, 1.0)
        # weight of each bond in the ev of its layer, and the stiffness factor of the
        # bond between the surface layer and the next
        wt = {0: np.ones(L), 1: np.r_[twice, np.ones(L - 1)], -1: np.ones(L)}
        bf = {0: np.ones(L), 1: np.r_[stiff, np.ones(L - 1)], -1: np.r_[1.0, stiff, np.ones(L - 2)]}

        def nb(A, phase, dl):  # neighbour values; below the bottom: clamped
            B = np.zeros_like(A)
            if dl == 0:
                B[:] = A
            elif dl == 1:
                B[:-1] = A[1:]
            else:
                B[1:] = A[:-1]
            return B * phase

        def forces(X):
            U = X[:, :3]
            Th = X[:, 3:] if rot else np.zeros_like(U)
            ev = sum(has[dl] * wt[dl] * ((nb(U, ph, dl) - U) @ n) for n, ph, dl in bonds) / (2 * d)
            F = np.zeros((L, 3), complex)
            M = np.zeros((L, 3), complex)
            for n, ph, dl in bonds:
                ok = has[dl][:, None]
                N = _cross_matrix(n)
                pair = (2 * G * S / d) * (nb(U, ph, dl) - U + (d / 2) * (Th + nb(Th, ph, dl)) @ N.T)
                f = bf[dl][:, None]
                w_nb = nb(wt[-dl], 1.0, dl)  # the neighbour's weight of this bond
                F += ok * (f * pair + (S * lam / 2) * np.outer(wt[dl] * ev + w_nb * nb(ev, ph, dl), n))
                if rot:
                    tang = f * (pair - np.outer(pair @ n, n))
                    Cm = c_t * np.outer(n, n) + c_b * (np.eye(3) - np.outer(n, n))
                    M += ok * ((d / 2) * tang @ N.T - f * S * d * (Th - nb(Th, ph, dl)) @ Cm)
            return np.hstack([F, M]) if rot else F

        # the coupling reaches two layers (ev of a neighbour): probing every
        # fifth layer at once gives the columns without overlap; keep the upper
        # band of the mass-scaled matrix (band[bw + i - j, j] = A[i, j], i <= j)
        n_all = L * nd
        bw = 3 * nd - 1
        band = np.zeros((bw + 1, n_all), complex)
        w = np.tile(inv_sqrt_mass, L)
        for first in range(5):
            for c in range(nd):
                X = np.zeros((L, nd), complex)
                X[first::5, c] = 1.0
                Fx = -forces(X).ravel()
                for l in range(first, L, 5):
                    j = l * nd + c
                    i = np.arange(max(l - 2, 0) * nd, j + 1)
                    band[bw + i - j, j] = Fx[i] * w[i] * w[j]
        w2 = eig_banded(band, eigvals_only=True, select="i", select_range=(0, 0))[0]
        uz = 0.0
        if top_uz:  # eigenvector by inverse iteration on the banded matrix
            ab = np.zeros((2 * bw + 1, n_all), complex)
            ab[: bw + 1] = band
            for k in range(1, bw + 1):  # lower band: A[j + k, j] = conj(A[j, j + k])
                ab[bw + k, : n_all - k] = np.conj(band[bw - k, k:])
            ab[bw] -= w2 * (1 + 1e-10)
            v = np.ones(n_all, complex)
            for _ in range(3):
                v = solve_banded((bw, bw), ab, v)
                v /= np.linalg.norm(v)
            uz = abs(v[2]) ** 2 / m
        out.append((math.sqrt(max(w2, 0.0)), uz))
    out = np.array(out)
    return (out[:, 0], out[:, 1]) if top_uz else out[:, 0]
