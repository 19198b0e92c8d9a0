"""Loading diagrams of mdca quasi-static runs (docs/output.md, /observables/boundary_<face>).

Generic: the driven face is the face with a prescribed velocity; the loaded
component c is the one it moved most along; the opposite face (fixed, or absent:
then taken at rest at the box edge) closes the gauge length L, the distance
between the two layers of automata. stress = F_c n_a / area, strain =
(u_c(driven) - u_c(opposite)) n_a / L (a the face normal axis): a normal test
if c = a, simple shear otherwise. Free faces across the load give the lateral
strain (Poisson's ratio)."""

import numpy as np

from . import material

_AX = {"x": 0, "y": 1, "z": 2}
_OPP = {"min": "max", "max": "min"}


def _faces(f):
    obs = f["observables"]
    return {k[len("boundary_"):]: obs[k] for k in obs if k.startswith("boundary_")}


def _attr(g, k):
    v = g.attrs.get(k)
    return v.decode() if isinstance(v, bytes) else v


def _layer_coord(f, g, axis):
    x0 = f["particles/automata/initial_position"]
    idx = np.sort(g["automaton"][:])
    return float(np.mean(x0[idx, axis])) if len(idx) else float("nan")


def _gauge(f, faces, face, axis, comp):
    """(displacement of the opposite layer along comp [T], gauge length)."""
    g = faces[face]
    side = face.split("_")[1]
    opp = f"{face[0]}_{_OPP[side]}"
    c1 = _layer_coord(f, g, axis)
    if opp in faces and "displacement" in faces[opp]:
        h = faces[opp]
        return h["displacement/value"][:, comp], abs(c1 - _layer_coord(f, h, axis))
    box = f["particles/automata/box"]
    lo = float(box["offset"][axis])
    edge = lo if side == "max" else lo + float(box["edges"][axis])
    return 0.0, abs(c1 - edge)


def diagram(f):
    """Loading diagram of an open h5py file, or None if it has no driven face."""
    faces = _faces(f)
    driven = [k for k, g in faces.items() if _attr(g, "condition") == "velocity" and "force" in g]
    if not driven:
        return None
    face = driven[0]
    g = faces[face]
    u = g["displacement/value"][:]
    n = g["outward_normal"][:]
    a = int(np.argmax(np.abs(n)))
    c = int(np.argmax(np.abs(u[-1])))
    u_opp, L = _gauge(f, faces, face, a, c)
    strain = (u[:, c] - u_opp) * n[a] / L
    stress = g["force/value"][:, c] * n[a] / float(g["area"][()])
    out = {"face": face, "component": "xyz"[c], "normal_axis": "xyz"[a],
           "kind": "normal" if a == c else "shear", "gauge_length": L,
           "time": g["force/time"][:], "strain": strain, "stress": stress, "lateral": None}
    if a == c:
        for k, h in faces.items():
            b = _AX[k[0]]
            if b == a or _attr(h, "condition") != "free" or not k.endswith("max"):
                continue
            ul, Lb = _gauge(f, faces, k, b, b)
            lat = (h["displacement/value"][:, b] - ul) / Lb
            out["lateral"] = {"face": k, "strain": lat}
            break
    return out


def fit_slope(x, y, start=0.3):
    """Least-squares slope over the part of the diagram beyond start x the
    largest |x| (skips the start-up transient of the ramp)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    sel = np.abs(x) >= start * np.max(np.abs(x))
    if sel.sum() < 2:
        return float("nan")
    return float(np.polyfit(x[sel], y[sel], 1)[0])


def theory_modulus(f, dg):
    """(name, value) of the continuum slope of this test, from the scenario's material
    (mdca_tools.material: derived from the scenario text, checked against mdca's)."""
    c = material.from_file(f)
    G, lam, E = c["G"], c["lam"], c["E"]
    mode = material.scenario_of(f)["rotation"]["mode"]
    if dg["kind"] == "shear":
        return ("2G", 2 * G) if mode == "none" else ("G", G)
    if dg["lateral"] is not None:  # free lateral faces: uniaxial stress
        return "E", E
    return "λ+2G", lam + 2 * G


def column_slope(G, lam, layers):
    """The exact static slope σ/ε of a cubic lattice column of `layers` layers in uniaxial
    strain, from the law: every axial bond carries σ_b = 2G e_b + (λ/2)(εv_i + εv_j), with εv
    of an automaton the mean strain of its two axial bonds, and half the strain of its one
    bond in an end layer (docs/output.md). The end layers soften it below λ + 2G."""
    n = layers - 1
    a = np.diag(np.full(n, 2 * G + lam / 2)) + np.diag(np.full(n - 1, lam / 4), 1) \
        + np.diag(np.full(n - 1, lam / 4), -1)
    return float(n / np.linalg.solve(a, np.ones(n)).sum())


def poisson_theory(f):
    return material.from_file(f)["nu"]


def interior_shear(f, dg, skip=2):
    """Shear modulus and automaton rotation in the interior of a simple-shear run, away from
    the grips' boundary layers: from the displacement and rotation frames, the local shear
    γ = d<u_c>/dz fitted over the layers more than `skip` layers from either grip, the shear
    stress from the diagram at the frame times (uniform across the layers at equilibrium).
    Returns (modulus between the last two frames, mean interior rotation about the shear
    axis over γ/2 at the last frame, signed), or None without the frames."""
    g = f["particles/automata"]
    if dg["kind"] != "shear" or "displacement" not in g:
        return None
    a, c = _AX[dg["normal_axis"]], _AX[dg["component"]]
    x0 = g["initial_position"][:]
    coord = np.round(x0[:, a] / float(g.attrs["size"]) * 1e6) / 1e6
    levels = np.unique(coord)
    inner = levels[skip:-skip] if len(levels) > 2 * skip + 2 else levels
    t_frames = g["displacement/time"][:]
    gam, tau = [], []
    for k in (len(t_frames) - 2, len(t_frames) - 1):
        u = g["displacement/value"][k][:, c]
        means = np.array([u[coord == lv].mean() for lv in inner])
        zc = np.array([x0[coord == lv, a].mean() for lv in inner])
        gam.append(np.polyfit(zc, means, 1)[0])
        i = int(np.argmin(np.abs(dg["time"] - t_frames[k])))
        tau.append(dg["stress"][i])
    modulus = (tau[1] - tau[0]) / (gam[1] - gam[0])
    rotation = None
    if "rotation" in g:
        # spin of u_c(x_a): θ_b with b = a × c: ½ ∂u_c/∂x_a · ε_bac.
        b = 3 - a - c
        sign = 1.0 if (a, c, b) in ((2, 0, 1), (0, 1, 2), (1, 2, 0)) else -1.0
        th = g["rotation/value"][-1][:, b]
        sel = np.isin(coord, inner)
        rotation = float(th[sel].mean() / (sign * 0.5 * gam[1]))
    return float(modulus), rotation
