"""Figures of the paper's experiments from mdca output files.

    python3 -m mdca_tools.figures RESULTS_DIR [--out FIGDIR] [--time 40e-6]

RESULTS_DIR holds <scenario>.h5 files (scripts/reproduce-paper writes them);
missing files are skipped with a message. Writes
  lamb_plane_y0.png       |v| in the plane Y = 0 at 40 us, five Lamb variants (paper Fig. 3)
  loading_diagrams.png    stress vs strain with the theoretical slope (paper Fig. 4)
  rotation_wave_plane.png      omega_x along the bar at several times
  rotation_wave_spherical.png  rotation-axis component of omega in the plane z = 0
"""

import argparse
import contextlib
import math
import os
import sys

import numpy as np
from scipy.interpolate import griddata

from . import loading
from .rayleigh import rayleigh_speed


def _plt():
    """matplotlib.pyplot on the Agg backend, imported on first use (the `plot` extra), so
    that `--help` works without it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _lognorm(*args, **kwargs):
    from matplotlib.colors import LogNorm

    return LogNorm(*args, **kwargs)


def _h5py():
    """h5py, imported on first use (the `analysis` extra)."""
    import h5py

    return h5py

# Paper Fig. 3 panels a-e
LAMB_VARIANTS = [
    ("lamb", "a) cubic, own rotation"),
    ("lamb_2d_hex_norotation", "b) 2D close packing, no rotation"),
    ("lamb_fcc_norotation", "c) FCC, no rotation"),
    ("lamb_norotation", "d) cubic, no rotation"),
    ("lamb_fcc", "e) FCC, own rotation"),
]
LOADING = ["simple_shear", "simple_shear_norotation", "simple_shear_fcc",
           "uniaxial_tension", "uniaxial_compression", "uniaxial_strain"]


def _skip(msg):
    print(f"figures: skip {msg}", file=sys.stderr)


def _nearest(times, t):
    return int(np.argmin(np.abs(np.asarray(times) - t)))


def _derived(f, k):
    return float(f["parameters/derived"][k][()])


def lamb_plane(path, t_target=40e-6):
    """The Lamb field in the plane Y = 0 (the 2D model is that plane):
    dict x, depth, v [n, 3], vertical component, t, d, vp, vs, mode.
    Uses the plane probe plane_y0 if there is one, else the nearest frame."""
    with _h5py().File(path, "r") as f:
        g = f["particles/automata"]
        dim = int(g.attrs.get("dimension_of_model", 3))
        der = f["parameters/derived"]
        mode = der.attrs.get("rotation_mode", "")
        mode = mode.decode() if isinstance(mode, bytes) else str(mode)
        out = {"d": _derived(f, "automaton_size"), "vp": _derived(f, "vp"), "vs": _derived(f, "vs"),
               "mode": mode, "dim": dim}
        o = f.get("observables/plane_y0")
        if dim == 3 and o is not None and "velocity" in o:
            k = _nearest(o["velocity/time"][:], t_target)
            x0 = o["initial_position"][:]
            v = o["velocity/value"][k]
            t = float(o["velocity/time"][k])
        else:
            if "velocity" not in g:
                raise KeyError(f"{path}: no velocity frames and no plane_y0 probe")
            k = _nearest(g["velocity/time"][:], t_target)
            x0 = g["initial_position"][:]
            t = float(g["velocity/time"][k])
            if dim == 3:
                sel = np.flatnonzero(x0[:, 1] <= x0[:, 1].min() + 1e-3 * out["d"])
                v = g["velocity/value"][k][sel]
                x0 = x0[sel]
            else:
                v = g["velocity/value"][k]
        depth_axis = 2 if dim == 3 else 1
        out.update(x=x0[:, 0], depth=x0[:, depth_axis], v=np.asarray(v, float),
                   vertical=np.asarray(v[:, depth_axis], float), t=t)
        return out


def plot_lamb_variants(results, path, t_target=40e-6, names=LAMB_VARIANTS):
    """One panel per variant: |v| / max|v| on a log scale (a common scale for 3D
    point and 2D line loads), with the continuum P, S, Rayleigh fronts."""
    avail = [(n, lab) for n, lab in names if os.path.exists(os.path.join(results, n + ".h5"))]
    for n, _ in names:
        if (n, _) not in avail:
            _skip(f"{n}.h5 (Lamb variant) not in {results}")
    if not avail:
        return None
    fig, axs = _plt().subplots(1, len(avail), figsize=(3.0 * len(avail) + 0.8, 3.4), dpi=80,
                            squeeze=False, constrained_layout=True)
    im = None
    for ax, (n, lab) in zip(axs[0], avail):
        p = lamb_plane(os.path.join(results, n + ".h5"), t_target)
        mag = np.linalg.norm(p["v"], axis=1)
        mag = mag / mag.max()
        h = 1e-3  # 1 mm pixels: small files, finer than d = 2.5 mm
        gx = np.arange(0, p["x"].max() + h, h)
        gz = np.arange(0, p["depth"].max() + h, h)
        img = griddata(np.column_stack([p["x"], p["depth"]]), mag, tuple(np.meshgrid(gx, gz)),
                       method="nearest")
        im = ax.imshow(np.clip(img, 1e-3, None), origin="upper", cmap="viridis",
                       extent=[0, gx[-1], gz[-1], 0], norm=_lognorm(1e-3, 1), interpolation="nearest")
        t = p["t"]
        a = np.linspace(0, math.pi / 2, 100)
        fronts = [(p["vp"], "w--"), (p["vs"], "r--")]
        if p["mode"] == "none":
            fronts.append((math.sqrt(2) * p["vs"], "r:"))  # the lattice S speed without rotation
        for c, st in fronts:
            ax.plot(c * t * np.sin(a), c * t * np.cos(a), st, lw=0.8)
        ax.plot([rayleigh_speed(p["vp"], p["vs"]) * t], [0], "v", color="orange", ms=6, clip_on=False)
        ax.set_xlim(0, gx[-1])
        ax.set_ylim(gz[-1], 0)
        ax.set_title(f"{lab}\nt = {t * 1e6:.1f} µs", fontsize=8)
        ax.set_xlabel("x [m]", fontsize=8)
        ax.tick_params(labelsize=7)
    axs[0][0].set_ylabel("depth [m]", fontsize=8)
    cb = fig.colorbar(im, ax=axs[0].tolist(), shrink=0.9)
    cb.set_label("|v| / max |v|", fontsize=8)
    fig.suptitle("Lamb, plane Y = 0; dashed: P (white), S (red); dotted: √2·vs; ▼: Rayleigh", fontsize=8)
    fig.savefig(path)
    _plt().close(fig)
    return path


def plot_loading(results, path, names=LOADING):
    rows = []
    for n in names:
        fn = os.path.join(results, n + ".h5")
        if not os.path.exists(fn):
            _skip(f"{n}.h5 (loading diagram) not in {results}")
            continue
        with _h5py().File(fn, "r") as f:
            dg = loading.diagram(f)
            if dg is None:
                _skip(f"{n}.h5 has no face with a prescribed velocity")
                continue
            rows.append((n, dg, loading.theory_modulus(f, dg)))
    if not rows:
        return None
    fig, axs = _plt().subplots(1, len(rows), figsize=(3.0 * len(rows), 3.0), dpi=80, squeeze=False,
                            constrained_layout=True)
    for ax, (n, dg, (tn, tv)) in zip(axs[0], rows):
        e, s = dg["strain"], dg["stress"]
        k = loading.fit_slope(e, s)
        ax.plot(e * 1e6, s / 1e6, "k.-", ms=2, lw=0.8, label=f"mdca: {k / 1e9:.2f} GPa")
        ee = np.array([0, e[np.argmax(np.abs(e))]])
        ax.plot(ee * 1e6, tv * ee / 1e6, "r--", lw=1, label=f"{tn} = {tv / 1e9:.2f} GPa")
        lab = "γ" if dg["kind"] == "shear" else "ε"
        ax.set_xlabel(f"{lab}_{dg['normal_axis']}{dg['component']} [1e-6]", fontsize=8)
        ax.set_ylabel("stress [MPa]", fontsize=8)
        ax.set_title(n, fontsize=8)
        ax.legend(fontsize=7)
        ax.tick_params(labelsize=7)
    fig.savefig(path)
    _plt().close(fig)
    return path


def _probe_field(f, probe, field):
    o = f.get(f"observables/{probe}")
    if o is None or field not in o:
        return None
    return o, o[f"{field}/time"][:], o[f"{field}/value"]


@contextlib.contextmanager
def _open_probe(results, name, probe, field):
    """(group, times, values) of a probe field of results/<name>.h5, or None (with a message)."""
    fn = os.path.join(results, name + ".h5")
    if not os.path.exists(fn):
        _skip(f"{name}.h5 not in {results}")
        yield None
        return
    with _h5py().File(fn, "r") as f:
        pf = _probe_field(f, probe, field)
        if pf is None:
            _skip(f"{name}.h5 has no probe '{probe}' with {field}")
        yield pf


def plot_rotation_wave_plane(results, path, ntimes=5):
    with _open_probe(results, "rotation_wave_plane", "axis", "angular_velocity") as pf:
        if pf is None:
            return None
        o, times, val = pf
        x = o["initial_position"][:, 0]
        order = np.argsort(x)
        fig, ax = _plt().subplots(figsize=(6, 3), dpi=80, constrained_layout=True)
        for k in np.linspace(0, len(times) - 1, ntimes + 1).round().astype(int)[1:]:
            ax.plot(x[order], val[k][order, 0], lw=1, label=f"t = {times[k] * 1e6:.1f} µs")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("ω_x [rad/s]")
        ax.set_title("plane rotation wave along the bar", fontsize=9)
        ax.legend(fontsize=7)
        fig.savefig(path)
        _plt().close(fig)
    return path


def plot_rotation_wave_spherical(results, path, ntimes=4):
    with _open_probe(results, "rotation_wave_spherical", "plane_z0", "angular_velocity") as pf:
        if pf is None:
            return None
        o, times, val = pf
        ax_name = o.attrs.get("axis", "z")
        ax_name = ax_name.decode() if isinstance(ax_name, bytes) else str(ax_name)
        a = "xyz".index(ax_name)
        u, w = [i for i in range(3) if i != a]
        x0 = o["initial_position"][:]
        ks = np.linspace(0, len(times) - 1, ntimes + 1).round().astype(int)[1:]
        # The driven component (the rotation axis of the source) is the largest one.
        comp = int(np.argmax([np.abs(val[ks[0]][:, c]).max() for c in range(3)]))
        fig, axs = _plt().subplots(1, len(ks), figsize=(2.8 * len(ks) + 0.6, 2.9), dpi=80, squeeze=False,
                                constrained_layout=True)
        for axx, k in zip(axs[0], ks):
            field = val[k][:, comp]
            # Each panel at its own scale (the field decays as it spreads), saturated at 30 % of
            # its maximum so that the weaker zones of the other sign show.
            vmax = float(np.max(np.abs(field))) or 1.0
            sc = axx.tripcolor(x0[:, u], x0[:, w], field / vmax, cmap="RdBu_r", vmin=-0.3, vmax=0.3,
                               shading="gouraud")
            axx.set_aspect("equal")
            axx.set_title(f"t = {times[k] * 1e6:.1f} µs, max {vmax:.2g} rad/s", fontsize=8)
            axx.tick_params(labelsize=6)
        fig.colorbar(sc, ax=axs[0].tolist(), shrink=0.9, label=f"ω_{'xyz'[comp]} / max (saturated at ±0.3)")
        fig.suptitle(f"spherical rotation wave, ω_{'xyz'[comp]} in the plane {ax_name} = centre "
                     f"(rotation axis {'xyz'[comp]}, horizontal)", fontsize=8)
        fig.savefig(path)
        _plt().close(fig)
    return path


def make_all(results, outdir, t_target=40e-6):
    os.makedirs(outdir, exist_ok=True)
    made = [
        plot_lamb_variants(results, os.path.join(outdir, "lamb_plane_y0.png"), t_target),
        plot_loading(results, os.path.join(outdir, "loading_diagrams.png")),
        plot_rotation_wave_plane(results, os.path.join(outdir, "rotation_wave_plane.png")),
        plot_rotation_wave_spherical(results, os.path.join(outdir, "rotation_wave_spherical.png")),
    ]
    return [m for m in made if m]


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python3 -m mdca_tools.figures", description=__doc__.split("\n")[0])
    ap.add_argument("results", help="directory with <scenario>.h5 files")
    ap.add_argument("--out", help="figure directory (default RESULTS/figures)")
    ap.add_argument("--time", type=float, default=40e-6, help="time of the Lamb snapshots [s]")
    a = ap.parse_args(argv)
    for p in make_all(a.results, a.out or os.path.join(a.results, "figures"), a.time):
        print(f"wrote {p} ({os.path.getsize(p) / 1e3:.0f} kB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
