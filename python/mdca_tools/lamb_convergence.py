"""Convergence of the Lamb surface response with the automaton size d (issue 9).

    python3 -m mdca_tools.lamb_convergence RESULTS [--json F] [--md F] [--png F]

reads the runs listed in RESULTS/runs.tsv (written by scripts/lamb-convergence) and compares the
surface u_z traces with the exact solutions:

* kind "point": the paper's Lamb problem, a vertical point force on the surface
  (scenarios/lamb_convergence.toml), against the exact 3D trace (mdca_tools.lamb, Pekeris /
  Kausel convolved with the sine dome);
* kind "buried": the same force on the automata of the second layer (depth 1.5 d), against the
  3D surface trace with the Rayleigh-wave depth factor of the source depth (an estimate);
* kind "slab": a line load on a cubic slab periodic in y (scenarios/lamb_convergence_slab.toml),
  against the exact 2D trace (Lamb's line load, lamb2d_sine_dome_surface_w below).

For each run and receiver r (5, 10 and, in the large box, 15 cm) it measures, over the window
[r/c_R - 1.5 T, r/c_R + 1.5 T]: the correlation coefficient (zero-lag normalised cross-
correlation) with the exact trace, the same at the best lag and that lag, the peak amplitude
ratio, the peak (arrival) time error and the RMS difference; between receivers, the Rayleigh
speed from the lag that best aligns the pulses (pulse to pulse), against the same measure on the
exact traces and against c_R. The order of convergence p of each error (error ~ C d^p) is fitted
over the automaton sizes. The effects are separated by measuring the same figures on references
built from the exact trace:

* "interpolated": the exact trace at the stencil automata, interpolated to r like the runs
  (the receivers are interpolated in r, see receiver_trace);
* "depth": the exact trace with the Rayleigh-wave depth factor for source and receivers at
  their automaton depth (d/2 for the surface row; an estimate: body waves get the same factor);
* "lattice": the exact trace filtered by the Rayleigh branch and surface amplitude of the sc MCA
  half-space (mdca_tools.lattice_dispersion.sc_surface_branch; the frequency-domain form of the
  filter of lamb_analysis.measure_surface, for a time trace at fixed r), depth included;
  "lattice_dispersion" and "lattice_amplitude" are its two parts alone (the branch's phase and
  Jacobian, and the surface amplitude with the depth and the form factor of the load).

The lattice prediction is also continued to automaton sizes that are not run
(predicted_convergence, down to d = 0.156 mm), for the asymptotic orders. The tables go to
RESULTS/convergence.md (everything) and RESULTS/convergence_compact.md (those of
docs/validation.md), the figure to RESULTS/lamb_convergence.png.
"""

import argparse
import csv
import json
import math
import os
import re
import subprocess
import sys
import time
import tomllib
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import IntegrationWarning, quad
from scipy.interpolate import CubicSpline

from .lamb import lamb_sine_dome_surface_w
from .lamb_analysis import _text, fit_peak, rayleigh_depth_factor
from .rayleigh import rayleigh_speed

KINDS = ("point", "buried", "slab")
KIND_TITLE = {"point": "point source on the surface (paper set-up)",
              "buried": "point source in the second layer (depth 1.5 d)",
              "slab": "line load on a slab periodic in y (plane Rayleigh wave)"}
#: automaton sizes of the study: 2.5 mm / m
REFINEMENTS = {"5": 0.5, "3.333": 0.75, "2.5": 1.0, "1.667": 1.5, "1.25": 2.0, "0.833": 3.0}
D0 = 2.5e-3
PAPER = dict(vp=5950.0, vs=3190.0, rho=7800.0, T=5e-6)
BURIED_LAYER = 1          # the buried source acts on the automata of layer k (depth (k + 1/2) d)
WINDOW_BEFORE, WINDOW_AFTER = 1.5, 1.5   # receiver window around r/c_R, in units of T
#: the references built from the exact trace (see the module docstring)
REFERENCES = ("interpolated", "depth", "lattice_amplitude", "lattice_dispersion", "lattice")


# --- the box ----------------------------------------------------------------

@dataclass(frozen=True)
class Box:
    lx: float
    ly: float
    lz: float
    t_end: float
    line_to: float
    radii: tuple


def derive_box(r_max, vp=PAPER["vp"], vs=PAPER["vs"], T=PAPER["T"], margin=2e-6, grid=5e-3,
               radii=None):
    """The smallest quarter-space box (mirrors at x = 0, y = 0, free surface z = 0, free far
    faces) in which no reflection reaches a surface receiver at r <= r_max before the end of
    its window r/c_R + 1.5 T plus `margin` (for the lattice's spread of the reflected P front).

    The fastest reflected wave is P: from the face x = Lx it travels 2 Lx - r, from y = Ly and
    z = Lz sqrt(r^2 + 4 L^2), each largest-r-strictest; so with P = vp (r_max/c_R + 1.5 T +
    margin): Lx >= (P + r_max)/2, Ly = Lz >= sqrt(P^2 - r_max^2)/2, rounded up to `grid`. The
    run ends at the window end rounded up to 0.5 us."""
    cR = rayleigh_speed(vp, vs)
    t_w = r_max / cR + WINDOW_AFTER * T
    path = vp * (t_w + margin)
    up = lambda v: math.ceil(v / grid - 1e-9) * grid
    lx = up((path + r_max) / 2)
    ly = up(math.sqrt(path * path - r_max * r_max) / 2)
    t_end = math.ceil(t_w / 0.5e-6 - 1e-9) * 0.5e-6
    if radii is None:
        radii = tuple(r for r in (0.05, 0.10, 0.15) if r <= r_max + 1e-12)
    return Box(round(lx, 6), round(ly, 6), round(ly, 6), round(t_end, 12), round(r_max + 0.01, 6),
               tuple(radii))


def first_reflection(box, r, vp=PAPER["vp"]):
    """Time of the first reflected P at a surface receiver at (r, 0, 0) (continuum)."""
    return min(2 * box.lx - r, math.hypot(r, 2 * box.ly), math.hypot(r, 2 * box.lz)) / vp


BOXES = {"near": derive_box(0.10), "far": derive_box(0.15),
         "test": derive_box(0.05, grid=10e-3)}


def _q(v):
    """A TOML value for --set: lengths and times in SI numbers."""
    return repr(float(v))


def run_overrides(kind, d, box, vp=PAPER["vp"]):
    """The --set arguments of one run (scenario, list of strings)."""
    dt = 0.2 * d / vp
    common = [f"specimen.size={_q(d)}", f"time.end={_q(box.t_end)}",
              f"probe[0].interval={_q(dt * 1.0001)}",          # every step
              f"probe[0].to=[{_q(box.line_to)}, 0, 0]"]
    if kind == "slab":
        n = [int(round(box.lx / d)), 4, int(round(box.lz / d))]
        sets = common + [f"specimen.layers=[{n[0]}, {n[1]}, {n[2]}]"]
        sets += [f"load[{j}].at=[0, {_q((j + 0.5) * d)}, 0]" for j in range(4)]
        return "lamb_convergence_slab.toml", sets
    sets = common + [f"specimen.extent=[{_q(box.lx)}, {_q(box.ly)}, {_q(box.lz)}]"]
    if kind == "buried":
        sets.append(f"load[0].at=[0, 0, {_q((BURIED_LAYER + 0.5) * d)}]")
    elif kind != "point":
        raise ValueError(f"unknown kind {kind!r}")
    return "lamb_convergence.toml", sets


def run_case(mdca, scenarios, kind, d, out, box, threads=2, extra=()):
    """Run one case (with the extra --set overrides); returns a row of runs.tsv (wall time,
    peak RSS of the child)."""
    scen, sets = run_overrides(kind, d, box)
    sets = sets + list(extra)
    cmd = [str(mdca), "run", os.path.join(scenarios, scen), "-o", out, "--force", "--quiet",
           "-j", str(threads)]
    for s in sets:
        cmd += ["--set", s]
    import tempfile

    with tempfile.TemporaryFile() as errf:   # a file, not a pipe: wait4 cannot block on a full pipe
        t0 = time.perf_counter()
        p = subprocess.Popen(cmd, stderr=errf)
        _, status, ru = os.wait4(p.pid, 0)   # the child's own peak RSS
        p.returncode = os.waitstatus_to_exitcode(status)
        wall = time.perf_counter() - t0
        errf.seek(0)
        err = errf.read().decode(errors="replace")
    code = p.returncode
    if code != 0:
        raise RuntimeError(f"mdca failed ({code}): {' '.join(cmd)}\n{err}")
    return {"kind": kind, "d_mm": f"{d * 1e3:.4f}", "file": os.path.basename(out),
            "wall_s": f"{wall:.1f}", "max_rss_mb": f"{ru.ru_maxrss / 1024:.0f}", "threads": str(threads),
            "command": " ".join(cmd)}


# --- reading a run ----------------------------------------------------------

_LEN = {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6, "µm": 1e-6}
_FORCE_TIME = {"N": 1.0, "kN": 1e3, "MN": 1e6, "s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6}


def _si(v, units):
    if isinstance(v, (int, float)):
        return float(v)
    m = re.fullmatch(r"\s*([-+0-9.eE]+)\s*(\S+)\s*", str(v))
    if not m or m.group(2) not in units:
        raise ValueError(f"cannot read the quantity {v!r}")
    return float(m.group(1)) * units[m.group(2)]


@dataclass
class Run:
    path: str
    kind: str            # "point" | "buried" | "slab"
    d: float
    vp: float
    vs: float
    rho: float
    G: float
    lam: float
    dt: float
    T: float
    F: float             # point: full-space force (N); slab: full-space line load (N/m)
    source_depth: float  # depth of the loaded automata
    receiver_depth: float
    t: np.ndarray
    r: np.ndarray        # horizontal distance of each automaton of the row from the load axis
    uz: np.ndarray       # [samples, automata]
    automata: int = 0
    steps: int = 0
    extent: tuple = ()
    meta: dict = field(default_factory=dict)
    #: the law at the surface: boundary.surface and the relative-rotation moduli (Pa)
    law: dict = field(default_factory=dict)

    @property
    def c_R(self):
        return rayleigh_speed(self.vp, self.vs)

    @property
    def line(self):
        return self.kind == "slab"


def read_run(path, probe="surface_line"):
    import h5py

    with h5py.File(path, "r") as f:
        st = _text(f["parameters"].attrs.get("status", "completed"))
        if st != "completed":
            raise ValueError(f"{path}: run status {st!r}")
        der = f["parameters/derived"]
        vals = {k: float(der[k][()]) for k in ("automaton_size", "automata", "steps", "vp", "vs",
                                               "density", "shear_modulus", "lambda", "dt")}
        val = vals.__getitem__
        par = f["parameters"]
        scen = tomllib.loads(_text(par["scenario_effective" if "scenario_effective" in par else "scenario"][()]))
        o = f[f"observables/{probe}"]
        x0 = o["initial_position"][:]
        t = o["displacement/time"][:]
        uz = o["displacement/value"][:, :, 2]
        edges = tuple(float(e) for e in f["particles/automata/box/edges"][:])
        d = val("automaton_size")
        meta = {"automata": int(val("automata")), "steps": int(val("steps"))}
        law = {"surface": _text(der.attrs.get("boundary_surface", "paper")),
               "c_t": float(der["c_t"][()]) if "c_t" in der else vals["shear_modulus"],
               "c_b": float(der["c_b"][()]) if "c_b" in der else vals["shear_modulus"]}
    loads = scen["load"]
    fn = loads[0]["function"]
    if fn.get("type") != "sine_dome":
        raise ValueError(f"{path}: the load is not a sine dome")
    T = _si(fn["duration"], _FORCE_TIME)
    amp = _si(loads[0]["amplitude"], _FORCE_TIME)
    line = scen.get("boundary", {}).get("y_min") == "periodic"
    if line:
        kind = "slab"
        ny = int(round(edges[1] / d))
        if len(loads) != ny or any(_si(l["amplitude"], _FORCE_TIME) != amp for l in loads):
            raise ValueError(f"{path}: a line load needs one equal load per row in y ({ny})")
        F = amp / d            # full-space load per metre of y
        r = x0[:, 0]
        zs = 0.5 * d
    else:
        at_z = _si(loads[0]["at"][2], _LEN)
        zs = (math.floor(at_z / d + 1e-9) + 0.5) * d
        kind = "point" if zs < d else "buried"
        F = amp
        r = np.hypot(x0[:, 0], x0[:, 1])
    order = np.argsort(r)
    return Run(path=path, kind=kind, d=d, vp=val("vp"), vs=val("vs"), rho=val("density"),
               G=val("shear_modulus"), lam=val("lambda"), dt=val("dt"), T=T, F=F,
               source_depth=zs, receiver_depth=float(x0[0, 2]), t=t, r=r[order], uz=uz[:, order],
               automata=meta["automata"], steps=meta["steps"], extent=edges, law=law)


def lagrange_weights(nodes, r):
    nodes = np.asarray(nodes, float)
    w = np.ones(len(nodes))
    for i in range(len(nodes)):
        for m in range(len(nodes)):
            if m != i:
                w[i] *= (r - nodes[m]) / (nodes[i] - nodes[m])
    return w


def receiver_stencil(rr, r, npts=4):
    """Indices of the npts automata of the row around r (half on each side) and the Lagrange
    weights that interpolate to r."""
    j = int(np.searchsorted(rr, r))
    lo = j - npts // 2
    if lo < 0 or lo + npts > len(rr):
        raise ValueError(f"r = {r} m is too close to the end of the surface row")
    idx = np.arange(lo, lo + npts)
    return idx, lagrange_weights(rr[idx], r)


def receiver_trace(run, r, npts=4):
    """u_z(t) at the horizontal distance r, by 4-point Lagrange interpolation in r over the
    surface row (no automaton sits at r: the load axis lies between four automata)."""
    idx, w = receiver_stencil(run.r, r, npts)
    return run.uz[:, idx] @ w


# --- exact solutions ----------------------------------------------------------

def lamb2d_impulse_w(t, x, vp, vs, rho):
    """Surface vertical displacement (positive along the load) at distance x from a vertical
    line load of unit impulse per unit length, delta(t), on a half-space in plane strain.

    Cagniard-de Hoop on the surface (the path is the real slowness axis p = t/x):
    w = Im[eta_p / R(p)] / (pi mu vs^2 x), eta_c = sqrt(1/c^2 - p^2) (Re >= 0, p + i0),
    R = (1/vs^2 - 2 p^2)^2 + 4 p^2 eta_p eta_s. Zero before x/vp; at the Rayleigh slowness
    1/c_R it has the simple pole A/(t - x/c_R) (lamb2d_rayleigh_residue): the Rayleigh pulse
    of u_z is the Hilbert transform of the load. Checked against the 3D solution integrated
    along the line (python/tests/test_lamb_convergence.py)."""
    mu = rho * vs * vs
    p = np.asarray(t, float) / x + 0j
    ep = np.sqrt(1 / vp**2 - p * p - 1e-300j)
    es = np.sqrt(1 / vs**2 - p * p - 1e-300j)
    R = (1 / vs**2 - 2 * p * p) ** 2 + 4 * p * p * ep * es
    w = np.imag(ep / R) / (math.pi * mu * vs * vs * x)
    return np.where(p.real * vp <= 1.0, 0.0, w)            # nothing before the P arrival


def lamb2d_rayleigh_residue(vp, vs, rho):
    """A with w ~ A/(t - x/c_R) near the Rayleigh arrival (independent of x)."""
    mu = rho * vs * vs
    p = 1.0 / rayleigh_speed(vp, vs)
    a, b = math.sqrt(p * p - 1 / vp**2), math.sqrt(p * p - 1 / vs**2)
    dR = 2 * (1 / vs**2 - 2 * p * p) * (-4 * p) - 8 * p * a * b - 4 * p * p * (p * b / a + a * p / b)
    return -a / (math.pi * mu * vs * vs * dR)


def lamb2d_sine_dome_surface_w(t, x, vp, vs, rho, q, T):
    """Surface u_z (positive along the load) at distance x for a line load q sin(pi t/T) on
    [0, T] (N/m): the impulse response convolved with the load; the Rayleigh pole is taken as
    a Cauchy principal value."""
    cR = rayleigh_speed(vp, vs)
    tP, tS, tR = x / vp, x / vs, x / cR
    A = lamb2d_rayleigh_residue(vp, vs, rho)
    w0 = math.pi / T
    f = lambda s: math.sin(w0 * s) if 0.0 <= s <= T else 0.0
    G = lambda tau: float(lamb2d_impulse_w(tau, x, vp, vs, rho))

    def reg(tau):
        if tau <= tS:
            return G(tau)
        if abs(tau - tR) < 1e-7 * tR:
            e = 1e-7 * tR
            return 0.5 * (G(tR + e) - A / e + G(tR - e) + A / e)
        return G(tau) - A / (tau - tR)

    out = []
    scale = abs(A) / T
    for ti in np.atleast_1d(np.asarray(t, float)):
        lo, hi = max(0.0, ti - T), ti
        a = max(lo, tP)
        tot = 0.0
        if hi > a:
            edges = [a] + [p for p in (tS, tR) if a < p < hi] + [hi]
            for e0, e1 in zip(edges[:-1], edges[1:]):
                tot += quad(lambda tau: reg(tau) * f(ti - tau), e0, e1, limit=200,
                            epsabs=1e-10 * scale * T)[0]
            b0 = max(lo, tS)
            if hi > b0:
                if b0 < tR < hi:
                    tot += A * quad(lambda tau: f(ti - tau), b0, hi, weight="cauchy", wvar=tR)[0]
                else:
                    tot += A * quad(lambda tau: f(ti - tau) / (tau - tR), b0, hi, limit=200)[0]
        out.append(q * tot)
    return np.reshape(out, np.shape(t))


@dataclass
class Material:
    vp: float
    vs: float
    rho: float
    T: float

    @property
    def c_R(self):
        return rayleigh_speed(self.vp, self.vs)

    @property
    def G(self):
        return self.rho * self.vs**2

    @property
    def lam(self):
        return self.rho * self.vp**2 - 2 * self.G


class ExactCache:
    """Exact surface traces on a uniform time grid, computed once per (geometry, r, grid) and
    kept in an .npz file (the 2D traces take seconds each)."""

    def __init__(self, path=None):
        self.path = path
        self.data = {}
        if path and os.path.exists(path):
            with np.load(path) as z:
                self.data = {k: z[k] for k in z.files}
        self.dirty = False

    def trace(self, line, mat, r, h, t1, F=1.0):
        """(t, u) on [0, t1] with step h for a unit load (scaled by F)."""
        key = f"{'2d' if line else '3d'}_r{r:.9f}_h{h:.4e}_t{t1:.4e}_{mat.vp}_{mat.vs}_{mat.rho}_{mat.T:.4e}"
        if key not in self.data:
            tg = np.arange(0.0, t1 + 0.5 * h, h)
            u = np.zeros_like(tg)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", IntegrationWarning)
                if line:
                    busy = tg > r / mat.vp
                    u[busy] = lamb2d_sine_dome_surface_w(tg[busy], r, mat.vp, mat.vs, mat.rho, 1.0, mat.T)
                else:  # zero before r/vp and, for the sine dome, after r/c_R + T
                    busy = (tg > r / mat.vp) & (tg < r / mat.c_R + mat.T)
                    u[busy] = lamb_sine_dome_surface_w(tg[busy], r, mat.vp, mat.vs, mat.rho, 1.0, mat.T)
            self.data[key] = u
            self.dirty = True
        u = self.data[key]
        return np.arange(len(u)) * h, F * u

    def save(self):
        if self.path and self.dirty:
            np.savez_compressed(self.path, **self.data)
            self.dirty = False


# --- filters of the exact trace ----------------------------------------------

def _fft_filter(tg, u, H):
    """Apply the transfer function H(omega) (omega >= 0) to the uniformly sampled u."""
    h = tg[1] - tg[0]
    n = 1 << int(math.ceil(math.log2(4 * len(u))))
    om = 2 * math.pi * np.fft.rfftfreq(n, h)
    return np.fft.irfft(np.fft.rfft(u, n) * H(om), n)[: len(u)]


def _taper_end(tg, u, t_keep):
    """Cosine taper from t_keep to the end of the grid (the 2D trace does not vanish: its
    1/t tail would otherwise wrap around in the FFT)."""
    w = np.ones_like(u)
    m = tg > t_keep
    if m.any():
        s = (tg[m] - t_keep) / (tg[-1] - t_keep)
        w[m] = 0.5 * (1 + np.cos(math.pi * s))
    return u * w


def depth_filter(tg, u, mat, zs, zr):
    """The Rayleigh-wave depth factor for a source at depth zs and a receiver at zr, per
    frequency (k = omega/c_R): an estimate of the surface trace between buried points."""
    H = lambda om: (rayleigh_depth_factor(om / mat.c_R * zs, mat.vp, mat.vs)
                    * rayleigh_depth_factor(om / mat.c_R * zr, mat.vp, mat.vs))
    return _fft_filter(tg, u, H)


@dataclass
class SurfaceBranch:
    """The Rayleigh branch of the sc MCA half-space (own rotation) in dimensionless form:
    s = k d, W = omega d / c_R, the surface amplitude ratio A(s)/A(0) with the depth factors
    of the long-wave limit (as lamb_analysis.measure_surface), up to the branch's end."""
    s: np.ndarray
    W: np.ndarray
    gain: np.ndarray

    @classmethod
    def compute(cls, mat, n=48, cache=None, s_min=0.05, surface="paper", c_t=None, c_b=None):
        """The branch of the law (surface treatment, relative-rotation moduli c_t and c_b,
        default G) that the runs use."""
        c_t = mat.G if c_t is None else c_t
        c_b = mat.G if c_b is None else c_b
        law = [surface, c_t, c_b]
        if cache and os.path.exists(cache):
            with open(cache) as fh:
                z = json.load(fh)
            if (z.get("material") == [mat.vp, mat.vs, mat.rho] and z.get("n") == n and z.get("s_min") == s_min
                    and z.get("law", ["paper", mat.G, mat.G]) == law):
                return cls(np.array(z["s"]), np.array(z["W"]), np.array(z["gain"]))
        from .lattice_dispersion import sc_surface_branch

        d = D0
        sb = np.r_[np.linspace(s_min, 0.5, n // 3, endpoint=False), np.linspace(0.5, math.pi, n - n // 3)]
        wb, uz = sc_surface_branch(sb, d, mat.rho, mat.G, mat.lam, "independent", top_uz=True,
                                   surface=surface, c_t=c_t, c_b=c_b)
        A = uz / wb
        zr = zs = d / 2
        h0 = (rayleigh_depth_factor(sb[0] / d * zr, mat.vp, mat.vs)
              * rayleigh_depth_factor(sb[0] / d * zs, mat.vp, mat.vs))
        # the branch as the surface mode: up to where the surface amplitude collapses (beyond,
        # the lowest mode of the slab is no longer the surface wave) or omega stops rising
        keep = np.ones(len(sb), bool)
        bad = np.flatnonzero((A / A[0] < 1e-3) | (np.r_[1.0, np.diff(wb)] <= 0))
        if len(bad):
            keep[bad[0]:] = False
        s = np.r_[0.0, sb[keep]]
        W = np.r_[0.0, wb[keep] * d / mat.c_R]
        gain = np.r_[1.0, (A / A[0] * h0)[keep]]
        if cache:
            with open(cache, "w") as fh:
                json.dump({"material": [mat.vp, mat.vs, mat.rho], "n": n, "s_min": s_min, "law": law,
                           "s": list(s), "W": list(W),
                           "gain": list(gain)}, fh)
        return cls(s, W, gain)


def lattice_filter(tg, u, mat, branch, d, r, line, parts=("dispersion", "amplitude")):
    """The exact trace u(t) at distance r as carried by the lattice Rayleigh branch.

    Per frequency omega the lattice wave has wavenumber k(omega) (branch inverted) instead of
    omega/c_R: phase exp(i (omega/c_R - k) r); its amplitude relative to the continuum is the
    surface gain A(k)/A(0) of lamb_analysis.measure_surface (depth of source and receivers
    included), the form factor cos(k d/2) of the load shared by the automata at x = +-d/2, and
    the Jacobian of the modal sum taken over omega instead of k: c_R/c_g, and for the point
    source's cylindrical wave also sqrt(k c_R/omega) (the Hankel function's 1/sqrt(k r)).
    No lattice wave above the end of the branch. Body waves are filtered as if they were
    Rayleigh waves: an estimate.

    parts selects the effects: "dispersion" (the phase, the Jacobian and the end of the
    branch) and "amplitude" (gain, depth and form factor at the lattice wavenumber, or at
    omega/c_R without "dispersion")."""
    cs = CubicSpline(branch.s, branch.W)
    s_end = branch.s[-1]
    disp, amp = "dispersion" in parts, "amplitude" in parts

    def H(om):
        W = om * d / mat.c_R
        if disp:
            ok = (W > 0) & (W < branch.W[-1])
            s = np.interp(W, branch.W, branch.s)          # monotonic branch: invert
            s = np.where(ok, s, 0.0)
            # c_g / c_R = dW/ds, c_ph / c_R = W/s
            cg = np.where(ok, cs(s, 1), 1.0)
            cph = np.where(ok & (s > 0), W / np.where(s > 0, s, 1.0), 1.0)
            jac = 1.0 / np.maximum(cg, 1e-3)
            if not line:
                jac = jac / np.sqrt(cph)
            out = jac * np.exp(1j * (W - s) * r / d)    # (omega/c_R - k) r
        else:
            s = W
            ok = W > 0
            out = np.ones_like(W, dtype=complex)
        if amp:
            out = out * np.interp(s, branch.s, branch.gain) * np.cos(0.5 * s)
        out = np.where(ok & (s < s_end), out, 0.0)
        out[om == 0] = 1.0
        return out

    return _fft_filter(tg, u, H)


# --- metrics -----------------------------------------------------------------

def window(r, c_R, T):
    return r / c_R - WINDOW_BEFORE * T, r / c_R + WINDOW_AFTER * T


def _fine(t, u, tf, smooth):
    """u(t) on the fine grid tf: cubic spline for the lattice traces (smooth, every step),
    linear for the exact ones (cusp at the Rayleigh arrival, fine grid)."""
    if smooth:
        return CubicSpline(t, u)(tf)
    return np.interp(tf, t, u)


def best_lag(ta, a, sa, tb, b, sb, win_b, lags, h=5e-9):
    """The lag tau that maximises the normalised cross-correlation
    C(tau) = int_W b(t) a(t - tau) dt / sqrt(int_W b^2 int_W a(t - tau)^2), W = win_b: the shift
    that best aligns a with b over b's window (b(t) ~ a(t - tau): b lags a by tau). By Cauchy-
    Schwarz C = 1 exactly at the shift of an exact copy, also where the window cuts the signal.
    a and b are (t, u, smooth) triples; lags the search range (lo, hi). Returns (tau, C(tau))."""
    tf = np.arange(win_b[0], win_b[1] + 0.5 * h, h)
    bf = _fine(tb, b, tf, sb)
    lo, hi = lags
    # a on [win_b - hi, win_b - lo]
    ta_f = np.arange(win_b[0] - hi - h, win_b[1] - lo + 1.5 * h, h)
    if ta_f[0] < ta[0] - 1e-12 or ta_f[-1] > ta[-1] + 1e-12:
        raise ValueError("the lag range leaves the first trace")
    af = _fine(ta, a, ta_f, sa)
    n = len(tf)
    k0 = int(round((win_b[0] - lo - ta_f[0]) / h))   # index of win_b[0] - lo in ta_f
    ks = np.arange(int(round((hi - lo) / h)) + 1)
    cum = np.r_[0.0, np.cumsum(af * af)]
    starts = k0 - ks                                 # a(t - tau_k) starts at this index
    C = np.array([np.dot(bf, af[i : i + n]) for i in starts])
    na = np.sqrt(np.maximum(cum[starts + n] - cum[starts], 1e-300))
    C = C / (na * math.sqrt(np.dot(bf, bf)))
    i = int(np.argmax(C))
    tau = lo + i * h
    if 0 < i < len(C) - 1:
        y0, y1, y2 = C[i - 1 : i + 2]
        den = y0 - 2 * y1 + y2
        if den < 0:
            tau += 0.5 * (y0 - y2) / den * h
    return float(tau), float(C[i])


def compare(t, u, te, e, r, c_R, T, smooth_u=True):
    """Figures of the trace u(t) (sampled at t) against the reference e(te) (fine grid) at the
    receiver r, over the window [r/c_R - 1.5 T, r/c_R + 1.5 T]."""
    lo, hi = window(r, c_R, T)
    hi = min(hi, t[-1], te[-1])
    w = (t >= lo) & (t <= hi)
    e_at = np.interp(t, te, e)
    uu, ee = u[w], e_at[w]
    corr = float(np.dot(uu, ee) / math.sqrt(np.dot(uu, uu) * np.dot(ee, ee)))
    we = (te >= lo) & (te <= hi)
    sign = 1.0 if e[we].max() > -e[we].min() else -1.0
    hw = 0.1 * T
    te_pk, e_pk = fit_peak(t[w], ee, hw, sign)           # the same estimator on both, at the same samples
    tu_pk, u_pk = fit_peak(t[w], uu, hw, sign)
    lag, corr_lag = best_lag(te, e, False, t, u, smooth_u, (lo, hi), (-T, T))
    return {"corr": corr, "corr_best_lag": corr_lag, "best_lag": lag,
            "peak": u_pk, "peak_ref": e_pk, "amplitude_ratio": u_pk / e_pk,
            "peak_time": tu_pk, "peak_time_ref": te_pk, "arrival_error": tu_pk - te_pk,
            "rms_norm": float(math.sqrt(np.mean((uu - ee) ** 2)) / abs(e_pk)),
            "window": [lo, hi], "polarity": sign}


def pulse_speed(t1, u1, s1, t2, u2, s2, r1, r2, c_R, T):
    """Rayleigh speed from pulse to pulse: (r2 - r1)/tau, tau the lag that best aligns the
    trace at r2 (over its window) with the trace at r1."""
    lo, hi = window(r2, c_R, T)
    hi = min(hi, t2[-1])
    tau0 = (r2 - r1) / c_R
    tau, rho = best_lag(t1, u1, s1, t2, u2, s2, (lo, hi),
                        (tau0 / 1.15, min(tau0 / 0.9, lo - t1[0] - 2e-8)))
    return {"lag": tau, "speed": (r2 - r1) / tau, "corr": rho}


def fit_order(ds, errs):
    """Least-squares fit of log|e| = log C + p log d; returns p, C and the orders between
    successive sizes. None where an error is zero, not finite or changes sign."""
    ds, errs = np.asarray(ds, float), np.asarray(errs, float)
    out = {"p": None, "C": None, "pairwise": [], "sign_change": bool(np.any(np.sign(errs) != np.sign(errs[0])))}
    if len(ds) < 2 or not np.all(np.isfinite(errs)) or np.any(errs == 0):
        return out
    order = np.argsort(ds)[::-1]
    ds, a = ds[order], np.abs(errs[order])
    out["pairwise"] = [float(math.log(a[i] / a[i + 1]) / math.log(ds[i] / ds[i + 1])) for i in range(len(ds) - 1)]
    p, lc = np.polyfit(np.log(ds), np.log(a), 1)
    out["p"], out["C"] = float(p), float(math.exp(lc))
    return out


# --- analysis of a set of runs ----------------------------------------------

def _material(run):
    return Material(run.vp, run.vs, run.rho, run.T)


def analyse_run(run, radii, cache, branch=None, h=0.02e-6, pairs=None):
    """All figures of one run: per receiver the run against the exact trace and against the
    references, the references against the exact trace, and the pulse-to-pulse speeds."""
    mat = _material(run)
    cR, T = mat.c_R, mat.T
    t_last = float(run.t[-1])
    t_grid_end = t_last + 20e-6    # room for the best-lag search and the 2D tail's taper
    res = {"kind": run.kind, "d": run.d, "automata": run.automata, "steps": run.steps, "t_last": t_last,
           "source_depth": run.source_depth, "receiver_depth": run.receiver_depth,
           "receivers": {}, "pulse_speed": {}}
    traces = {}
    for r in radii:
        if r / cR + WINDOW_AFTER * T > t_last + 1e-9:
            continue
        idx, w = receiver_stencil(run.r, r)
        u = run.uz[:, idx] @ w
        tg, e = cache.trace(run.line, mat, r, h, t_grid_end, run.F)
        refs = {}
        # (a) the exact trace at the stencil automata, interpolated like the run
        parts = [cache.trace(run.line, mat, float(rj), h, t_grid_end, run.F)[1] for rj in run.r[idx]]
        refs["interpolated"] = np.tensordot(w, np.array(parts), 1)
        ee = _taper_end(tg, e, t_last + 2e-6) if run.line else e
        # (a) source and receivers at their depth (estimate)
        refs["depth"] = depth_filter(tg, ee, mat, run.source_depth, run.receiver_depth)
        # (b) the lattice Rayleigh branch (surface sources only: the gain is that of the top automaton)
        if branch is not None and run.kind != "buried":
            refs["lattice"] = lattice_filter(tg, ee, mat, branch, run.d, r, run.line)
            refs["lattice_dispersion"] = lattice_filter(tg, ee, mat, branch, run.d, r, run.line, ("dispersion",))
            refs["lattice_amplitude"] = lattice_filter(tg, ee, mat, branch, run.d, r, run.line, ("amplitude",))
        key = f"{r * 100:g}"
        rec = {"r": r, "stencil_r": [float(v) for v in run.r[idx]],
               "vs_exact": compare(run.t, u, tg, e, r, cR, T)}
        for name, ref in refs.items():
            rec[f"{name}_vs_exact"] = compare(tg, ref, tg, e, r, cR, T, smooth_u=False)
            rec[f"vs_{name}"] = compare(run.t, u, tg, ref, r, cR, T)
        res["receivers"][key] = rec
        traces[key] = {"t": run.t, "u": u, "te": tg, "e": e, **{f"ref_{k}": v for k, v in refs.items()}}
    keys = sorted(traces, key=float)
    for i in range(len(keys)):
        for j in range(i + 1, len(keys)):
            k1, k2 = keys[i], keys[j]
            if pairs is not None and (k1, k2) not in pairs:
                continue
            r1, r2 = float(k1) / 100, float(k2) / 100
            a, b = traces[k1], traces[k2]
            ps = {"sim": pulse_speed(a["t"], a["u"], True, b["t"], b["u"], True, r1, r2, cR, T),
                  "exact": pulse_speed(a["te"], a["e"], False, b["te"], b["e"], False, r1, r2, cR, T)}
            for name in REFERENCES:
                if f"ref_{name}" in a:
                    ps[name] = pulse_speed(a["te"], a[f"ref_{name}"], False, b["te"], b[f"ref_{name}"], False,
                                           r1, r2, cR, T)
            # the cruder measure: from peak to peak (the peak times of the receivers' figures)
            ra, rb = res["receivers"][k1]["vs_exact"], res["receivers"][k2]["vs_exact"]
            pp_sim = (r2 - r1) / (rb["peak_time"] - ra["peak_time"])
            pp_ex = (r2 - r1) / (rb["peak_time_ref"] - ra["peak_time_ref"])
            ps["peak_to_peak"] = {"sim": pp_sim, "exact": pp_ex, "error_vs_exact_measure": pp_sim / pp_ex - 1,
                                  "error_vs_cR": pp_sim / cR - 1}
            sim, ex = ps["sim"]["speed"], ps["exact"]["speed"]
            ps["error_vs_exact_measure"] = sim / ex - 1
            ps["error_vs_cR"] = sim / cR - 1
            ps["exact_measure_vs_cR"] = ex / cR - 1
            if "lattice" in ps:
                ps["lattice_vs_exact_measure"] = ps["lattice"]["speed"] / ex - 1
            res["pulse_speed"][f"{k1}-{k2}"] = ps
    return res, traces


PREDICTION_SIZES = tuple(D0 / m for m in (1, 1.5, 2, 3, 4, 6, 8, 16))


def predicted_convergence(mat, branch, cache, radii=(0.05, 0.10), sizes=PREDICTION_SIZES, line=False,
                          h=0.02e-6, t_end=None):
    """The lattice prediction (exact trace filtered by the lattice Rayleigh branch, depth and
    surface amplitude included) against the exact trace at automaton sizes beyond what can be
    run: the same figures as for the runs, and their orders over the smallest sizes (the
    asymptotic order of the lattice Rayleigh wave)."""
    cR, T = mat.c_R, mat.T
    t_end = t_end or (max(radii) / cR + WINDOW_AFTER * T + 20e-6)
    ex = {r: cache.trace(line, mat, r, h, t_end, 1.0) for r in radii}
    rows = []
    for d in sizes:
        row = {"d": d, "receivers": {}, "pulse_speed": {}}
        pred = {}
        for r, (tg, e) in ex.items():
            ee = _taper_end(tg, e, t_end - 20e-6 + 2e-6) if line else e
            pred[r] = lattice_filter(tg, ee, mat, branch, d, r, line)
            row["receivers"][f"{r * 100:g}"] = {"vs_exact": compare(tg, pred[r], tg, e, r, cR, T, smooth_u=False)}
        rs = sorted(ex)
        for i in range(len(rs)):
            for j in range(i + 1, len(rs)):
                r1, r2 = rs[i], rs[j]
                (t1, e1), (t2, e2) = ex[r1], ex[r2]
                sp = pulse_speed(t1, pred[r1], False, t2, pred[r2], False, r1, r2, cR, T)
                se = pulse_speed(t1, e1, False, t2, e2, False, r1, r2, cR, T)
                row["pulse_speed"][f"{r1 * 100:g}-{r2 * 100:g}"] = {
                    "sim": sp, "exact": se, "error_vs_exact_measure": sp["speed"] / se["speed"] - 1,
                    "error_vs_cR": sp["speed"] / cR - 1}
        rows.append(row)
    cache.save()
    orders = convergence_orders({"p": rows}, sizes=len(rows))["p"]
    tail = convergence_orders({"p": rows[-3:]}, sizes=3)["p"]
    for k in orders:
        orders[k]["p_smallest3"] = tail[k]["p"]
    return {"rows": rows, "orders": orders}


#: the figures whose order of convergence is fitted: (label, getter of the signed error)
FIGURES = {
    "corr": ("1 - correlation", lambda rec: 1 - rec["vs_exact"]["corr"]),
    "amplitude": ("1 - amplitude ratio", lambda rec: 1 - rec["vs_exact"]["amplitude_ratio"]),
    "arrival": ("arrival error [s]", lambda rec: rec["vs_exact"]["arrival_error"]),
}


def convergence_orders(results, sizes=3):
    """Orders p for every kind, receiver and figure, and for the pulse-to-pulse speeds: fitted
    over the `sizes` largest automaton sizes ("p", the issue's three: 2.5, 1.667, 1.25 mm) and
    over all of them ("p_all", with 0.833 mm if it was run), with the pairwise orders."""
    out = {}
    for kind, runs in results.items():
        runs = sorted(runs, key=lambda x: -x["d"])
        ds = [x["d"] for x in runs]
        o = {}
        series = {}
        keys = set.intersection(*(set(x["receivers"]) for x in runs)) if runs else set()
        for key in sorted(keys, key=float):
            for fig, (_, get) in FIGURES.items():
                series[f"{fig}@{key}cm"] = [get(x["receivers"][key]) for x in runs]
        pk = set.intersection(*(set(x["pulse_speed"]) for x in runs)) if runs else set()
        for key in sorted(pk):
            series[f"speed@{key}cm"] = [x["pulse_speed"][key]["error_vs_exact_measure"] for x in runs]
            series[f"speed_vs_cR@{key}cm"] = [x["pulse_speed"][key]["error_vs_cR"] for x in runs]
        for name, errs in series.items():
            f = fit_order(ds[:sizes], errs[:sizes])
            fa = fit_order(ds, errs)
            f.update({"p_all": fa["p"], "C_all": fa["C"], "pairwise": fa["pairwise"],
                      "sign_change_all": fa["sign_change"], "d": ds, "errors": errs})
            o[name] = f
        out[kind] = o
    return out


# --- report -------------------------------------------------------------------

def _f(v, fmt):
    return "—" if v is None else format(v, fmt)


def markdown(summary):
    res, orders, runs = summary["results"], summary["orders"], summary["runs"]
    L = []
    L.append("Figures over the window [r/c_R − 1.5 T, r/c_R + 1.5 T] of each receiver. corr: zero-lag "
             "normalised cross-correlation Σue/√(Σu²Σe²) with the exact trace; corr*: the same at the best lag "
             "(lag: negative = the run is early); amp: peak ratio; Δt: peak time − exact peak time; "
             "c: Rayleigh speed from the lag that best aligns the pulses at the two receivers, against the same "
             "measure on the exact traces (c_ex) and c_R.")
    L.append("")
    for kind in KINDS:
        if kind not in res:
            continue
        rows = sorted(res[kind], key=lambda x: -x["d"])
        L.append(f"#### {KIND_TITLE[kind]}")
        L.append("")
        rk = sorted(set.intersection(*(set(x["receivers"]) for x in rows)), key=float)
        pk = sorted(set.intersection(*(set(x["pulse_speed"]) for x in rows)))
        head = ["d [mm]", "automata", "steps", "wall [s]", "RSS [MB]"]
        for k in rk:
            head += [f"corr {k}", f"corr* {k}", f"lag {k} [µs]", f"amp {k}", f"Δt {k} [µs]"]
        for k in pk:
            head += [f"c {k} [m/s]", f"c/c_ex − 1 ({k})", f"c/c_R − 1 ({k})", f"peak to peak: c/c_ex − 1 ({k})"]
        L.append("| " + " | ".join(head) + " |")
        L.append("|" + "---|" * len(head))
        for x in rows:
            m = runs.get(f"{kind}:{x['d'] * 1e3:.4f}", {})
            row = [f"{x['d'] * 1e3:.4g}", f"{x['automata']:,}", str(x["steps"]), m.get("wall_s", "—"),
                   m.get("max_rss_mb", "—")]
            for k in rk:
                v = x["receivers"][k]["vs_exact"]
                row += [f"{v['corr']:.4f}", f"{v['corr_best_lag']:.4f}", f"{v['best_lag'] * 1e6:+.2f}",
                        f"{v['amplitude_ratio']:.3f}", f"{v['arrival_error'] * 1e6:+.2f}"]
            for k in pk:
                v = x["pulse_speed"][k]
                row += [f"{v['sim']['speed']:.1f}", f"{v['error_vs_exact_measure'] * 100:+.2f} %",
                        f"{v['error_vs_cR'] * 100:+.2f} %", f"{v['peak_to_peak']['error_vs_exact_measure'] * 100:+.2f} %"]
            L.append("| " + " | ".join(row) + " |")
        o = orders.get(kind, {})
        n_all = len(rows)
        for pkey, label in (("p", f"order p ({min(3, n_all)} d)"), ("p_all", f"order p ({n_all} d)")):
            if pkey == "p_all" and n_all <= 3:
                continue
            row = [label, "", "", "", ""]
            for k in rk:
                row += [_f(o.get(f"corr@{k}cm", {}).get(pkey), ".2f"), "", "",
                        _f(o.get(f"amplitude@{k}cm", {}).get(pkey), ".2f"),
                        _f(o.get(f"arrival@{k}cm", {}).get(pkey), ".2f")]
            for k in pk:
                row += ["", _f(o.get(f"speed@{k}cm", {}).get(pkey), ".2f"),
                        _f(o.get(f"speed_vs_cR@{k}cm", {}).get(pkey), ".2f"), ""]
            L.append("| " + " | ".join(row) + " |")
        L.append("")
        ex = rows[0]["pulse_speed"]
        for k in pk:
            L.append(f"Exact traces, same measure: c_ex({k}) = {ex[k]['exact']['speed']:.1f} m/s "
                     f"({ex[k]['exact_measure_vs_cR'] * 100:+.2f} % against c_R = {summary['c_R']:.1f} m/s); "
                     f"from peak to peak {ex[k]['peak_to_peak']['exact']:.1f} m/s "
                     f"({ex[k]['peak_to_peak']['exact'] / summary['c_R'] * 100 - 100:+.2f} %).")
        L.append("")
        # effects
        refs = [n for n in REFERENCES if f"{n}_vs_exact" in rows[0]["receivers"][rk[0]]]
        head = ["d [mm]", "reference"]
        for k in rk:
            head += [f"corr {k}", f"amp {k}", f"Δt {k} [µs]"]
        for k in pk:
            head += [f"c/c_ex − 1 ({k})"]
        L.append("Effects: each reference against the exact trace, and the run against the reference.")
        L.append("")
        L.append("| " + " | ".join(head) + " |")
        L.append("|" + "---|" * len(head))
        for x in rows:
            for n in refs:
                for label, key in ((f"{n} vs exact", f"{n}_vs_exact"), (f"run vs {n}", f"vs_{n}")):
                    row = [f"{x['d'] * 1e3:.4g}", label]
                    for k in rk:
                        v = x["receivers"][k][key]
                        row += [f"{v['corr']:.4f}", f"{v['amplitude_ratio']:.3f}", f"{v['arrival_error'] * 1e6:+.2f}"]
                    for k in pk:
                        ps = x["pulse_speed"][k]
                        if n in ps:
                            val = (ps[n]["speed"] / ps["exact"]["speed"] - 1) if key.endswith("_vs_exact") \
                                else (ps["sim"]["speed"] / ps[n]["speed"] - 1)
                            row += [f"{val * 100:+.2f} %"]
                        else:
                            row += ["—"]
                    L.append("| " + " | ".join(row) + " |")
        L.append("")
    for kind, pr in summary.get("prediction", {}).items():
        rows = pr["rows"]
        rk = sorted(rows[0]["receivers"], key=float)
        pk = sorted(rows[0]["pulse_speed"])
        L.append(f"#### Lattice prediction continued to small d ({kind}): the exact trace filtered by the "
                 "lattice Rayleigh branch, against the exact trace")
        L.append("")
        head = ["d [mm]"]
        for k in rk:
            head += [f"corr {k}", f"amp {k}", f"Δt {k} [µs]"]
        for k in pk:
            head += [f"c/c_ex − 1 ({k})"]
        L.append("| " + " | ".join(head) + " |")
        L.append("|" + "---|" * len(head))
        for x in rows:
            row = [f"{x['d'] * 1e3:.4g}"]
            for k in rk:
                v = x["receivers"][k]["vs_exact"]
                row += [f"{v['corr']:.4f}", f"{v['amplitude_ratio']:.3f}", f"{v['arrival_error'] * 1e6:+.3f}"]
            for k in pk:
                row += [f"{x['pulse_speed'][k]['error_vs_exact_measure'] * 100:+.2f} %"]
            L.append("| " + " | ".join(row) + " |")
        o = pr["orders"]
        for pkey, label in (("p", "order p (all)"), ("p_smallest3", "order p (3 smallest d)")):
            row = [label]
            for k in rk:
                row += [_f(o[f"corr@{k}cm"][pkey], ".2f"), _f(o[f"amplitude@{k}cm"][pkey], ".2f"),
                        _f(o[f"arrival@{k}cm"][pkey], ".2f")]
            for k in pk:
                row += [_f(o[f"speed@{k}cm"][pkey], ".2f")]
            L.append("| " + " | ".join(row) + " |")
        L.append("")
    return "\n".join(L)


REF_LABEL = {"interpolated": "exact, interpolated from the stencil automata",
             "depth": "exact with source and receivers at their depth (estimate)",
             "lattice_amplitude": "lattice: surface amplitude only",
             "lattice_dispersion": "lattice: dispersion only",
             "lattice": "lattice prediction (both)"}


def markdown_compact(summary, effects_sizes=None):
    """The tables of docs/validation.md: the figures of every run with the fitted orders, the
    effects (references against the exact trace, the run against the lattice prediction) and
    the lattice prediction continued to small d."""
    parts = [runs_table(summary)]
    parts += [effects_table(summary, kind, effects_sizes) for kind in ("point", "slab") if kind in summary["results"]]
    parts += [prediction_table(summary, kind) for kind in summary.get("prediction", {})]
    return "\n".join(parts)


def _common_keys(summary, kinds):
    res = summary["results"]
    rk = sorted(set.intersection(*(set(x["receivers"]) for k in kinds for x in res[k])), key=float)
    pk = sorted(set.intersection(*(set(x["pulse_speed"]) for k in kinds for x in res[k])))
    return rk, pk


def runs_table(summary, kinds=None, receivers=None, speeds=None):
    """Every run of the study against the exact trace, with the fitted orders, and the
    pulse-to-pulse speed of the exact traces."""
    res, orders, runs = summary["results"], summary["orders"], summary["runs"]
    kinds = [k for k in (kinds or KINDS) if k in res]
    rk, pk = _common_keys(summary, kinds)
    rk = [k for k in rk if receivers is None or k in receivers]
    pk = [k for k in pk if speeds is None or k in speeds]
    L = []
    head = ["run", "d [mm]", "automata", "steps", "wall [s]", "peak RSS [MB]"]
    head += [f"corr {k} cm" for k in rk] + [f"amp {k} cm" for k in rk] + [f"Δt {k} cm [µs]" for k in rk]
    for k in pk:
        head += [f"c({k} cm)/c_ex − 1", f"c({k} cm)/c_R − 1"]
    L.append("| " + " | ".join(head) + " |")
    L.append("|" + "---|" * len(head))
    for kind in kinds:
        rows = sorted(res[kind], key=lambda x: -x["d"])
        for x in rows:
            m = runs.get(f"{kind}:{x['d'] * 1e3:.4f}", {})
            rec = x["receivers"]
            row = [kind, f"{x['d'] * 1e3:.4g}", f"{x['automata']:,}", str(x["steps"]), m.get("wall_s", "—"),
                   m.get("max_rss_mb", "—")]
            row += [f"{rec[k]['vs_exact']['corr']:.3f}" for k in rk]
            row += [f"{rec[k]['vs_exact']['amplitude_ratio']:.3f}" for k in rk]
            row += [f"{rec[k]['vs_exact']['arrival_error'] * 1e6:+.2f}" for k in rk]
            for k in pk:
                v = x["pulse_speed"][k]
                row += [f"{v['error_vs_exact_measure'] * 100:+.2f} %", f"{v['error_vs_cR'] * 100:+.2f} %"]
            L.append("| " + " | ".join(row) + " |")
        o = orders[kind]
        n = len(rows)
        for pkey, label in (("p", f"order p, {rows[0]['d'] * 1e3:.3g}–{rows[min(2, n - 1)]['d'] * 1e3:.3g} mm"),
                            ("p_all", f"order p, {rows[0]['d'] * 1e3:.3g}–{rows[-1]['d'] * 1e3:.3g} mm")):
            if pkey == "p_all" and n <= 3:
                continue
            row = [kind, label, "", "", "", ""]
            row += [_f(o[f"corr@{k}cm"][pkey], ".2f") for k in rk]
            row += [_f(o[f"amplitude@{k}cm"][pkey], ".2f") for k in rk]
            row += [_f(o[f"arrival@{k}cm"][pkey], ".2f") for k in rk]
            for k in pk:
                row += [_f(o[f"speed@{k}cm"][pkey], ".2f"), _f(o[f"speed_vs_cR@{k}cm"][pkey], ".2f")]
            L.append("| " + " | ".join(row) + " |")
    L.append("")
    ex = {k: res[k][0]["pulse_speed"] for k in kinds}
    for k in pk:
        L.append(f"Pulse to pulse on the exact traces ({k} cm), against c_R = {summary['c_R']:.1f} m/s: "
                 + "; ".join(f"{kind} c_ex = {ex[kind][k]['exact']['speed']:.1f} m/s "
                             f"({ex[kind][k]['exact_measure_vs_cR'] * 100:+.2f} %)"
                             for kind in kinds if kind != "buried") + ".")
    L.append("")
    return "\n".join(L)


def _figure_head(label, rk, pk):
    head = ["d [mm]", label]
    head += [f"corr {k}" for k in rk] + [f"amp {k}" for k in rk] + [f"Δt {k} [µs]" for k in rk]
    head += [f"c({k})/c_ex − 1" for k in pk]
    return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]


def _figure_cells(rec, rk, key):
    """corr, amp and Δt of the comparison `key` at every receiver."""
    return ([f"{rec[k][key]['corr']:.3f}" for k in rk] + [f"{rec[k][key]['amplitude_ratio']:.3f}" for k in rk]
            + [f"{rec[k][key]['arrival_error'] * 1e6:+.2f}" for k in rk])


def effects_table(summary, kind, sizes=None):
    """Each reference (exact trace at the automata, at depth, the lattice filters) against the
    exact trace, the run, and the run against the lattice prediction."""
    res = summary["results"]
    rk, pk = _common_keys(summary, [kind])
    rows = sorted(res[kind], key=lambda x: -x["d"])
    if sizes:
        rows = [x for x in rows if any(abs(x["d"] - e) < 1e-9 for e in sizes)]
    L = _figure_head(f"{kind}: trace", rk, pk)
    for x in rows:
        rec = x["receivers"]
        items = [(REF_LABEL[n], f"{n}_vs_exact", n) for n in REFERENCES if f"{n}_vs_exact" in rec[rk[0]]]
        items += [("**run**", "vs_exact", "sim"), ("run against the lattice prediction", "vs_lattice", None)]
        for label, key, psk in items:
            if key not in rec[rk[0]]:
                continue
            row = [f"{x['d'] * 1e3:.4g}", label] + _figure_cells(rec, rk, key)
            for k in pk:
                ps = x["pulse_speed"][k]
                if psk is None:
                    val = ps["sim"]["speed"] / ps["lattice"]["speed"] - 1 if "lattice" in ps else None
                else:
                    val = ps[psk]["speed"] / ps["exact"]["speed"] - 1 if psk in ps else None
                row += ["—" if val is None else f"{val * 100:+.2f} %"]
            L.append("| " + " | ".join(row) + " |")
    L.append("")
    return "\n".join(L)


def prediction_table(summary, kind):
    """The lattice prediction (the exact trace filtered by the lattice Rayleigh branch)
    continued to small d, against the exact trace, with its orders."""
    pr = summary["prediction"][kind]
    prow = pr["rows"]
    prk = sorted(prow[0]["receivers"], key=float)
    ppk = sorted(prow[0]["pulse_speed"])
    L = _figure_head(f"{kind}: lattice prediction", prk, ppk)
    for x in prow:
        row = [f"{x['d'] * 1e3:.4g}", ""] + _figure_cells(x["receivers"], prk, "vs_exact")
        row += [f"{x['pulse_speed'][k]['error_vs_exact_measure'] * 100:+.2f} %" for k in ppk]
        L.append("| " + " | ".join(row) + " |")
    o = pr["orders"]
    for pkey, label in (("p", "order p, all"), ("p_smallest3", "order p, 3 smallest d")):
        row = ["", label]
        row += [_f(o[f"corr@{k}cm"][pkey], ".2f") for k in prk]
        row += [_f(o[f"amplitude@{k}cm"][pkey], ".2f") for k in prk]
        row += [_f(o[f"arrival@{k}cm"][pkey], ".2f") for k in prk]
        row += [_f(o[f"speed@{k}cm"][pkey], ".2f") for k in ppk]
        L.append("| " + " | ".join(row) + " |")
    L.append("")
    return "\n".join(L)


def far_table(summary, r="15"):
    """The larger box: the receiver at r cm against the exact trace and against the lattice
    prediction, the pulse-to-pulse speeds that end there, and the orders."""
    res, orders, runs = summary["results"], summary["orders"], summary["runs"]
    kinds = [k for k in KINDS if k in res]
    _, pk = _common_keys(summary, kinds)
    pk = [k for k in pk if k.endswith(f"-{r}")]
    head = ["run", "d [mm]", "automata", "steps", "wall [s]", "peak RSS [MB]", f"corr {r} cm", f"amp {r} cm",
            f"Δt {r} cm [µs]"] + [f"c({k} cm)/c_ex − 1" for k in pk]
    head += [f"run against the lattice prediction at {r} cm: corr, amp, Δt [µs]"]
    L = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for kind in kinds:
        rows = sorted(res[kind], key=lambda x: -x["d"])
        for x in rows:
            m = runs.get(f"{kind}:{x['d'] * 1e3:.4f}", {})
            v = x["receivers"][r]["vs_exact"]
            lat = x["receivers"][r].get("vs_lattice")
            row = [kind, f"{x['d'] * 1e3:.4g}", f"{x['automata']:,}", str(x["steps"]), m.get("wall_s", "—"),
                   m.get("max_rss_mb", "—"), f"{v['corr']:.3f}", f"{v['amplitude_ratio']:.3f}",
                   f"{v['arrival_error'] * 1e6:+.2f}"]
            row += [f"{x['pulse_speed'][k]['error_vs_exact_measure'] * 100:+.2f} %" for k in pk]
            row += ["—" if lat is None else
                    f"{lat['corr']:.4f}, {lat['amplitude_ratio']:.3f}, {lat['arrival_error'] * 1e6:+.2f}"]
            L.append("| " + " | ".join(row) + " |")
        o = orders[kind]
        row = [kind, f"order p, {rows[0]['d'] * 1e3:.3g}–{rows[min(2, len(rows) - 1)]['d'] * 1e3:.3g} mm",
               "", "", "", "", _f(o[f"corr@{r}cm"]["p"], ".2f"), _f(o[f"amplitude@{r}cm"]["p"], ".2f"),
               _f(o[f"arrival@{r}cm"]["p"], ".2f")]
        row += [_f(o[f"speed@{k}cm"]["p"], ".2f") for k in pk] + [""]
        L.append("| " + " | ".join(row) + " |")
    L.append("")
    ex = {k: res[k][0]["pulse_speed"] for k in kinds}
    L.append(f"Pulse to pulse on the exact traces, against c_R = {summary['c_R']:.1f} m/s: "
             + "; ".join(f"{kind} ({k} cm) c_ex = {ex[kind][k]['exact']['speed']:.1f} m/s "
                         f"({ex[kind][k]['exact_measure_vs_cR'] * 100:+.2f} %)"
                         for kind in kinds if kind != "buried" for k in pk) + ".")
    L.append("")
    return "\n".join(L)


def plot(summary, traces, path):
    """Top rows: the traces at each receiver and d against the exact one (dashed: the lattice
    prediction at the finest d); bottom row: the errors against d on log-log axes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    res, orders = summary["results"], summary["orders"]
    kinds = [k for k in KINDS if k in res]
    rk = sorted({k for kind in kinds for x in res[kind] for k in x["receivers"]}, key=float)
    fig = plt.figure(figsize=(13.0, 2.5 * len(rk) + 3.2), dpi=80)
    gs = fig.add_gridspec(len(rk) + 1, 12, height_ratios=[1] * len(rk) + [1.25])
    cols = plt.cm.viridis(np.linspace(0, 0.85, 4))
    span = 12 // max(len(kinds), 1)
    q_ref = 10e3 / D0            # slab traces scaled to the line load 10 kN / 2.5 mm
    for ci, kind in enumerate(kinds):
        runs = sorted(res[kind], key=lambda x: -x["d"])
        for ri, key in enumerate(rk):
            ax = fig.add_subplot(gs[ri, ci * span : (ci + 1) * span])
            t0 = float(key) / 100 / summary["c_R"]
            shown = False
            for j, x in enumerate(runs):
                tr = traces.get((kind, x["d"]), {}).get(key)
                if tr is None:
                    continue
                k = q_ref * x["d"] / 10e3 if kind == "slab" else 1.0   # F = 10 kN per automaton: q = F/d
                if not shown:
                    ax.plot((tr["te"] - t0) * 1e6, tr["e"] * k * 1e9, "k-", lw=2, label="exact (surface)")
                    shown = True
                ax.plot((tr["t"] - t0) * 1e6, tr["u"] * k * 1e9, color=cols[j % 4], lw=1,
                        label=f"d = {x['d'] * 1e3:.3g} mm")
                if j == len(runs) - 1 and "ref_lattice" in tr:
                    ax.plot((tr["te"] - t0) * 1e6, tr["ref_lattice"] * k * 1e9, "--", color="tab:red", lw=0.9,
                            label=f"lattice prediction, {x['d'] * 1e3:.3g} mm")
            ax.set_xlim(-WINDOW_BEFORE * 5, WINDOW_AFTER * 5)
            ax.axhline(0, color="0.7", lw=0.5)
            ax.set_title(f"{kind}, r = {key} cm", fontsize=9)
            ax.tick_params(labelsize=7)
            if ri == len(rk) - 1:
                ax.set_xlabel("t − r/c_R [µs]", fontsize=8)
            ax.set_ylabel("u_z [nm]" + (" (q = 4 MN/m)" if kind == "slab" else " (F = 10 kN)"), fontsize=7)
            if ri == 0:
                ax.legend(fontsize=5.5, loc="upper left")
    names = [("corr", "1 − correlation"), ("amplitude", "|1 − amplitude ratio|"),
             ("arrival", "|arrival error| [µs]"), ("speed", "|c/c_ex − 1| (pulse to pulse)")]
    styles = {"point": "-o", "buried": ":s", "slab": "--^"}
    for i, (fig_key, label) in enumerate(names):
        ax = fig.add_subplot(gs[len(rk), 3 * i : 3 * i + 3])
        for kind in kinds:
            runs = sorted(res[kind], key=lambda x: -x["d"])
            ds = np.array([x["d"] * 1e3 for x in runs])
            keys = rk if fig_key != "speed" else sorted(set.intersection(*(set(x["pulse_speed"]) for x in runs)))
            for j, key in enumerate(keys):
                if fig_key == "speed":
                    y = [abs(x["pulse_speed"][key]["error_vs_exact_measure"]) for x in runs]
                    o = orders[kind].get(f"speed@{key}cm", {})
                elif all(key in x["receivers"] for x in runs):
                    y = [abs(FIGURES[fig_key][1](x["receivers"][key])) for x in runs]
                    o = orders[kind].get(f"{fig_key}@{key}cm", {})
                else:
                    continue
                y = np.array(y) * (1e6 if fig_key == "arrival" else 1.0)
                p = o.get("p")
                ax.loglog(ds, y, styles[kind], color=plt.cm.tab10(j), ms=3, lw=1,
                          label=f"{kind} {key}" + (f": p = {p:.2f}" if p is not None else ""))
        pr = summary.get("prediction", {}).get("point")
        if pr:   # the lattice prediction of the point source, continued to small d
            prow = pr["rows"]
            pds = np.array([x["d"] * 1e3 for x in prow])
            keys = sorted(prow[0]["pulse_speed"]) if fig_key == "speed" else sorted(prow[0]["receivers"], key=float)
            for j, key in enumerate(keys):
                if fig_key == "speed":
                    y = [abs(x["pulse_speed"][key]["error_vs_exact_measure"]) for x in prow]
                else:
                    y = [abs(FIGURES[fig_key][1](x["receivers"][key])) for x in prow]
                y = np.array(y) * (1e6 if fig_key == "arrival" else 1.0)
                ax.loglog(pds, y, "-", color=plt.cm.tab10(j), lw=2.5, alpha=0.25,
                          label=f"lattice prediction, point {key}" if j == 0 else None)
        ax.set_xlabel("d [mm]", fontsize=8)
        ax.set_title(label, fontsize=9)
        ax.xaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xticks([0.156, 0.3125, 0.625, 1.25, 2.5, 5][: 6 if any(x["d"] > 4e-3 for k in kinds for x in res[k]) else 5])
        ax.tick_params(labelsize=7, which="both")
        ax.legend(fontsize=5.5)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def read_manifest(results):
    path = os.path.join(results, "runs.tsv")
    if not os.path.exists(path):
        return []
    with open(path) as fh:
        return list(csv.DictReader(fh, delimiter="\t"))


def analyse_all(results, manifest=None, radii=None, with_lattice=True, cache_name="exact_cache.npz",
                branch=None, predict=True):
    """Analyse every run of the manifest (default RESULTS/runs.tsv; the last row per kind and
    size wins). Returns (summary, traces). predict=False skips the lattice prediction continued
    to small d (the runs' own lattice references are kept)."""
    rows = manifest if manifest is not None else read_manifest(results)
    latest = {}
    for m in rows:
        latest[(m["kind"], m["d_mm"])] = m
    cache = ExactCache(os.path.join(results, cache_name) if cache_name else None)
    out, traces = {}, {}
    mat = None
    law = None
    for (kind, _), m in sorted(latest.items(), key=lambda kv: (KINDS.index(kv[0][0]), -float(kv[0][1]))):
        run = read_run(os.path.join(results, m["file"]))
        mat = _material(run)
        if law is None:
            law = run.law
        elif run.law != law:
            raise ValueError(f"{m['file']}: the surface law {run.law} differs from the other runs' {law}")
        if with_lattice and branch is None and run.kind != "buried":
            branch = SurfaceBranch.compute(mat, cache=os.path.join(results, "surface_branch.json"), **law)
        rr = radii or [r for r in (0.05, 0.10, 0.15)]
        res, tr = analyse_run(run, rr, cache, branch)
        res["wall_s"] = m.get("wall_s")
        res["max_rss_mb"] = m.get("max_rss_mb")
        out.setdefault(kind, []).append(res)
        traces[(kind, run.d)] = tr
        cache.save()
    prediction = {}
    if predict and branch is not None and mat is not None:
        for kind, line in (("point", False), ("slab", True)):
            if kind in out:
                rr = sorted({float(k) / 100 for x in out[kind] for k in x["receivers"]})
                prediction[kind] = predicted_convergence(mat, branch, cache, radii=tuple(rr), line=line,
                                                         t_end=out[kind][0]["t_last"] + 20e-6)
    summary = {"results": out, "orders": convergence_orders(out), "prediction": prediction,
               "runs": {f"{m['kind']}:{m['d_mm']}": m for m in latest.values()},
               "c_R": mat.c_R if mat else None, "law": law,
               "material": None if mat is None else {"vp": mat.vp, "vs": mat.vs, "rho": mat.rho, "T": mat.T}}
    return summary, traces


def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return o


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python3 -m mdca_tools.lamb_convergence", description=__doc__.split("\n")[0])
    ap.add_argument("results", help="folder with runs.tsv and the run files (scripts/lamb-convergence)")
    ap.add_argument("--json", help="default RESULTS/convergence.json")
    ap.add_argument("--md", help="default RESULTS/convergence.md")
    ap.add_argument("--png", help="default RESULTS/lamb_convergence.png")
    ap.add_argument("--radii", default="0.05,0.10,0.15", help="receivers in m (those whose window fits the run)")
    ap.add_argument("--no-lattice", action="store_true", help="skip the lattice prediction (saves ~10 s)")
    a = ap.parse_args(argv)
    radii = [float(v) for v in a.radii.split(",")]
    summary, traces = analyse_all(a.results, radii=radii, with_lattice=not a.no_lattice)
    if not summary["results"]:
        print(f"no runs listed in {os.path.join(a.results, 'runs.tsv')}", file=sys.stderr)
        return 1
    js = a.json or os.path.join(a.results, "convergence.json")
    md = a.md or os.path.join(a.results, "convergence.md")
    png = a.png or os.path.join(a.results, "lamb_convergence.png")
    with open(js, "w") as fh:
        json.dump(_jsonable(summary), fh, indent=1)
    text = markdown(summary)
    with open(md, "w") as fh:
        fh.write(text + "\n")
    with open(os.path.splitext(md)[0] + "_compact.md", "w") as fh:
        fh.write(markdown_compact(summary) + "\n")
    plot(summary, traces, png)
    print(text)
    print(f"wrote {js}, {md}, {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
