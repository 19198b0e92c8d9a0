#!/usr/bin/env python3
"""Validate an mdca output file against the H5MD 1.1 layout and basic physics.

Usage: python3 tests/check_h5md.py OUT.h5 SCENARIO.toml

Checks the H5MD structure (/h5md, /particles/automata, /connectivity, /observables,
/parameters), the probes (`[[probe]]`) and loading diagrams (`boundary_<face>`, `load_<k>`)
under /observables with their own step/time, the hard links of step/time, dtypes, chunking and units, that the stored
scenario equals the scenario file, that time = step * dt, and the energy balance (total +
dissipated - external work, against the bound stored in /observables@energy_balance_bound).
Prints a short summary and exits 0 when everything holds; prints every failed check and
exits 1 otherwise (2 when the arguments or imports are wrong).
"""

import re
import sys

try:
    import h5py
    import numpy as np
except ImportError as e:  # pragma: no cover - depends on the machine
    print(f"check_h5md: {e}; run `pip install h5py numpy`", file=sys.stderr)
    sys.exit(2)

try:
    import tomllib
except ImportError:  # Python < 3.11: fall back to the defaults of mdca
    tomllib = None

UNITS = {
    "position": "m",
    "velocity": "m s-1",
    "angular_velocity": "rad s-1",
    "rotation": "rad",
    "displacement": "m",
    "stress": "Pa",
}
OBSERVABLES = [
    "kinetic_energy",
    "rotational_energy",
    "elastic_energy",
    "total_energy",
    "external_work",
    "dissipated_work",
    "shadow_correction",
    "max_bond_strain",
]
# Dimensionless observables carry no unit.
UNITLESS = {"max_bond_strain"}


class Checker:
    def __init__(self):
        self.failures = []

    def check(self, cond, msg):
        if not cond:
            self.failures.append(msg)
        return bool(cond)


def as_str(v):
    if isinstance(v, bytes):
        return v.decode("utf-8")
    if isinstance(v, np.ndarray) and v.shape == ():
        return as_str(v[()])
    return str(v)


def expectations(scenario_text):
    """Fields and precisions the scenario asks for (defaults as documented)."""
    fields = None
    precision = "f32"
    position_precision = "f64"
    mode = "independent"
    mdanalysis = False
    if tomllib is not None:
        doc = tomllib.loads(scenario_text)
        out = doc.get("output", {})
        fields = out.get("fields")
        precision = out.get("precision", precision)
        position_precision = out.get("position_precision", position_precision)
        mdanalysis = out.get("mdanalysis_compat", False)
        mode = doc.get("rotation", {}).get("mode", mode)
    if fields is None:
        fields = ["position", "velocity"]
        if mode != "none":
            fields.append("angular_velocity")
    seen = []
    for f in fields:
        if f not in seen:
            seen.append(f)
    return seen, precision, position_precision, mdanalysis


def main(argv):
    if len(argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    path, scenario_path = argv[1], argv[2]
    with open(scenario_path, encoding="utf-8") as fh:
        scenario_text = fh.read()
    c = Checker()
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        print(f"check_h5md: {path}: cannot open as HDF5: {e}", file=sys.stderr)
        return 1
    try:
        return validate(c, f, path, scenario_path, scenario_text)
    except KeyError as e:
        print(f"check_h5md: {path}: a required HDF5 object is missing: {e}", file=sys.stderr)
        for m in c.failures:
            print(f"  - {m}", file=sys.stderr)
        return 1
    finally:
        f.close()


def validate(c, f, path, scenario_path, scenario_text):
    # What the run was asked for: the scenario after --set overrides, as stored.
    effective = scenario_text
    if "parameters/scenario_effective" in f:
        effective = as_str(f["parameters/scenario_effective"][()])
    fields, precision, position_precision, mdanalysis = expectations(effective)
    doc = tomllib.loads(effective) if tomllib is not None else None
    damped = doc is not None and doc.get("damping", {}).get("type", "none") != "none"

    # /h5md
    h5md = f.get("h5md")
    if c.check(h5md is not None, "/h5md is missing"):
        c.check(
            list(h5md.attrs.get("version", [])) == [1, 1],
            f"/h5md@version is {h5md.attrs.get('version')}, expected [1, 1]",
        )
        author = h5md.get("author")
        c.check(
            author is not None and "name" in author.attrs,
            "/h5md/author@name is missing",
        )
        creator = h5md.get("creator")
        if c.check(creator is not None, "/h5md/creator is missing"):
            c.check(
                as_str(creator.attrs.get("name", "")) == "mdca",
                f"/h5md/creator@name is {creator.attrs.get('name')!r}, expected 'mdca'",
            )
            c.check(
                as_str(creator.attrs.get("version", "")) != "",
                "/h5md/creator@version is missing or empty",
            )

    # /parameters
    params = f["parameters"]
    derived = params["derived"]
    dt = float(derived["dt"][()])
    n_expected = int(derived["automata"][()])
    every = int(derived["output_every"][()])
    steps = int(derived["steps"][()])
    status = as_str(params.attrs.get("status", ""))
    c.check(
        status == "completed",
        f"/parameters@status is {status!r} ({as_str(params.attrs.get('status_message', ''))}), "
        "expected 'completed'",
    )
    # counts are integers
    for name in ("automata", "bonds", "steps", "output_every", "observables_every", "ghosts"):
        c.check(np.issubdtype(derived[name].dtype, np.integer),
                f"/parameters/derived/{name} is {derived[name].dtype}, expected an integer")
    # provenance (docs/output.md)
    prov = params.get("provenance")
    if c.check(prov is not None, "/parameters/provenance is missing"):
        a = prov.attrs
        for name in ("mdca_version", "git_commit", "command_line", "host", "start_utc", "end_utc",
                     "hdf5_version"):
            c.check(name in a, f"/parameters/provenance@{name} is missing")
        iso = re.compile(r"^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ$")
        c.check(bool(iso.match(as_str(a.get("start_utc", "")))), f"start_utc is {a.get('start_utc')!r}")
        c.check(bool(iso.match(as_str(a.get("end_utc", "")))), f"end_utc of a finished run is {a.get('end_utc')!r}")
        c.check(as_str(a.get("start_utc", "")) <= as_str(a.get("end_utc", "")), "end_utc is before start_utc")
        c.check(int(a.get("threads", 0)) >= 1, f"threads is {a.get('threads')!r}")
        c.check(int(a.get("mpi_ranks", 0)) >= 1, f"mpi_ranks is {a.get('mpi_ranks')!r}")
        c.check(float(a.get("wall_seconds", -1)) > 0, f"wall_seconds is {a.get('wall_seconds')!r}")
        c.check(" run " in f" {as_str(a.get('command_line', ''))} ", f"command_line is {a.get('command_line')!r}")
        commit = as_str(a.get("git_commit", ""))
        c.check(commit == "unknown" or re.match(r"^[0-9a-f]{40}(-dirty)?$", commit) is not None,
                f"git_commit is {commit!r}")
        # the library mdca linked (h5py may bring its own)
        c.check(re.match(r"^\d+\.\d+\.\d+$", as_str(a.get("hdf5_version", ""))) is not None,
                f"hdf5_version is {a.get('hdf5_version')!r}")
    stored = as_str(params["scenario"][()])
    c.check(
        stored == scenario_text,
        f"/parameters/scenario differs from {scenario_path} "
        f"({len(stored)} vs {len(scenario_text)} characters)",
    )

    # /particles/automata
    g = f["particles/automata"]
    box = g["box"]
    c.check(int(box.attrs.get("dimension", -1)) == 3, "box@dimension is not 3")
    # Dimension of the model (2 for the planar packings, values per unit thickness).
    dim_model = int(g.attrs.get("dimension_of_model", -1))
    c.check(dim_model in (2, 3), f"automata@dimension_of_model is {dim_model}, expected 2 or 3")
    two_d = dim_model == 2
    boundary = box.attrs.get("boundary")
    c.check(
        boundary is not None
        and len(boundary) == 3
        and all(isinstance(as_str(b), str) and as_str(b) in ("none", "periodic") for b in boundary),
        f"box@boundary is {boundary!r}, expected 3 strings 'none' or 'periodic'",
    )
    c.check(box["edges"].shape == (3,), f"box/edges has shape {box['edges'].shape}")
    c.check(np.all(box["edges"][:] > 0), "box/edges are not positive")

    x0 = g["initial_position"]
    n = x0.shape[0]
    c.check(x0.shape == (n, 3), f"initial_position has shape {x0.shape}")
    c.check(n == n_expected, f"N = {n} but /parameters/derived/automata = {n_expected}")
    mass = g["mass"]
    c.check(mass.shape == (n,), f"mass has shape {mass.shape}, expected ({n},)")
    mass_unit = "kg m-1" if two_d else "kg"
    c.check(as_str(mass.attrs.get("unit", "")) == mass_unit, f"mass@unit is not '{mass_unit}'")
    c.check(np.all(mass[:] > 0), "some masses are not positive")
    if not mdanalysis:
        c.check(as_str(x0.attrs.get("unit", "")) == "m", "initial_position@unit is not 'm'")
    if two_d:
        c.check(np.all(x0[:, 2] == 0.0), "a 2D model has automata off the plane z = 0")

    t_frames = None
    first = fields[0]
    for name in fields:
        if not c.check(name in g, f"/particles/automata/{name} is missing"):
            continue
        s = g[name]
        comps = 6 if name == "stress" else 3
        step, time, value = s["step"], s["time"], s["value"]
        t = step.shape[0]
        if t_frames is None:
            t_frames = t
        c.check(step.shape == (t_frames,), f"{name}/step has shape {step.shape}")
        c.check(time.shape == (t_frames,), f"{name}/time has shape {time.shape}")
        c.check(
            value.shape == (t_frames, n, comps),
            f"{name}/value has shape {value.shape}, expected ({t_frames}, {n}, {comps})",
        )
        c.check(value.chunks is not None, f"{name}/value is not chunked")
        c.check(
            value.maxshape[0] is None,
            f"{name}/value maxshape is {value.maxshape}, expected unlimited frames",
        )
        c.check(as_str(time.attrs.get("unit", "")) == "s", f"{name}/time@unit is not 's'")
        if name == "position":
            want = np.float64 if position_precision == "f64" else np.float32
        else:
            want = np.float64 if precision == "f64" else np.float32
        c.check(value.dtype == want, f"{name}/value dtype is {value.dtype}, expected {np.dtype(want)}")
        unit = UNITS[name]
        if not (unit == "m" and mdanalysis):
            c.check(
                as_str(value.attrs.get("unit", "")) == unit,
                f"{name}/value@unit is {value.attrs.get('unit')!r}, expected {unit!r}",
            )
        if name != first:
            c.check(
                s["step"] == g[f"{first}/step"],
                f"{name}/step is not a hard link of {first}/step",
            )
            c.check(
                s["time"] == g[f"{first}/time"],
                f"{name}/time is not a hard link of {first}/time",
            )
        if name != "position":
            v = value[:]
            c.check(np.all(np.isfinite(v)), f"{name}/value has non-finite entries")
    extra = [k for k in UNITS if k in g and k not in fields]
    c.check(not extra, f"fields {extra} were written but not asked for")

    step = g[f"{first}/step"][:]
    time = g[f"{first}/time"][:]
    tf = len(step)
    c.check(tf >= 1, "no frames")
    frames_expected = steps // every + 1 + (1 if steps % every else 0)
    c.check(
        tf == frames_expected,
        f"{tf} frames, expected {frames_expected} ({steps} steps, output every {every})",
    )
    c.check(step[0] == 0, f"the first frame is step {step[0]}, expected 0")
    c.check(np.all(np.diff(step) > 0), "steps are not increasing")
    c.check(
        np.all((step[:-1] % every) == 0) and step[-1] == steps,
        f"steps {step.tolist()} are not multiples of {every} ending at {steps}",
    )
    ref = step.astype(np.float64) * dt
    err = np.abs(time - ref)
    c.check(
        np.all(err <= 1e-12 * np.maximum(np.abs(ref), dt)),
        f"time != step * dt (dt = {dt!r}): worst relative error {np.max(err / np.maximum(ref, dt)):.3e}",
    )

    if "position" in fields and tf >= 1:
        c.check(
            np.array_equal(g["position/value"][0], x0[:]),
            "frame 0 positions differ from initial_position",
        )
        pos = g["position/value"][:]
        c.check(np.all(np.isfinite(pos)), "position/value has non-finite entries")
    if "velocity" in fields and tf >= 1:
        c.check(
            np.all(g["velocity/value"][0] == 0),
            "frame 0 velocities are not zero (the specimen starts at rest)",
        )
    if two_d and "velocity" in fields:
        c.check(np.all(g["velocity/value"][:, :, 2] == 0), "a 2D model moves out of its plane")

    # /connectivity
    bonds = f["connectivity/bonds"]
    c.check(
        bonds.ndim == 2 and bonds.shape[1] == 2,
        f"connectivity/bonds has shape {bonds.shape}, expected [Nb, 2]",
    )
    c.check(np.issubdtype(bonds.dtype, np.integer), f"connectivity/bonds dtype is {bonds.dtype}")
    b = bonds[:]
    c.check(b.size > 0, "connectivity/bonds is empty")
    if b.size:
        c.check(b.min() >= 0 and b.max() < n, f"bond indices outside [0, {n})")
        c.check(np.all(b[:, 0] != b[:, 1]), "a bond joins an automaton to itself")
    c.check(
        set(f["connectivity"].keys()) == {"bonds"},
        f"/connectivity holds {sorted(f['connectivity'].keys())}, expected only bonds",
    )
    c.check("parameters/mirror_bonds" in f, "/parameters/mirror_bonds is missing")
    if "parameters/mirror_bonds" in f:
        m = f["parameters/mirror_bonds"][:]
        c.check(m.ndim == 2 and m.shape[1] == 2, f"parameters/mirror_bonds has shape {m.shape}")
        if m.size:
            c.check(m.min() >= 0 and m.max() < n, f"mirror bond indices outside [0, {n})")

    # /observables
    obs = {}
    for name in OBSERVABLES:
        key = f"observables/{name}"
        if not c.check(key in f, f"/{key} is missing"):
            continue
        o = f[key]
        v = o["value"]
        c.check(v.shape == (tf,), f"{key}/value has shape {v.shape}, expected ({tf},)")
        c.check(o["step"] == g[f"{first}/step"], f"{key}/step is not a hard link of {first}/step")
        c.check(o["time"] == g[f"{first}/time"], f"{key}/time is not a hard link of {first}/time")
        e_unit = "" if name in UNITLESS else "J m-1" if two_d else "J"
        c.check(as_str(v.attrs.get("unit", "")) == e_unit, f"{key}/value@unit is not '{e_unit}'")
        obs[name] = v[:]
    if len(obs) == len(OBSERVABLES):
        total, work = obs["total_energy"], obs["external_work"]
        c.check(np.all(np.isfinite(total)) and np.all(np.isfinite(work)), "non-finite energies")
        c.check(total[0] == 0.0, f"total_energy at frame 0 is {total[0]!r}, expected 0")
        parts = obs["kinetic_energy"] + obs["rotational_energy"] + obs["elastic_energy"]
        c.check(
            np.allclose(parts, total, rtol=1e-9, atol=1e-300),
            "total_energy != kinetic + rotational + elastic",
        )
        dissipated = obs["dissipated_work"]
        c.check(damped or np.all(dissipated == 0.0), "dissipated_work is not 0 without damping")
        c.check(np.all(np.diff(dissipated) >= -1e-12 * max(1e-300, float(np.max(np.abs(dissipated))))),
                "dissipated_work decreases")
        scale = float(np.max(np.abs(work)))
        if c.check(scale > 0, "external_work is zero at every frame: nothing loaded the body"):
            gap = np.abs(total + dissipated - work)
            k = int(np.argmax(gap))
            c.check(
                gap[k] <= 1e-2 * scale,
                f"energy balance broken at frame {k} (step {step[k]}): total {total[k]:.6e} J, "
                f"external work {work[k]:.6e} J, dissipated {dissipated[k]:.6e} J, "
                f"gap {gap[k] / scale:.3e} of max work",
            )
        # The final figures (docs/output.md): the bound recomputed from the series.
        a = f["observables"].attrs
        names = ["error", "relative_error", "max_error", "bound", "bound_verlet",
                 "bound_nonlinear", "max_bond_strain", "scale", "step", "met"]
        if c.check(all(f"energy_balance_{n}" in a for n in names),
                   "/observables@energy_balance_* attributes are missing"):
            e = total + dissipated - work - total[0]
            sc = np.maximum.accumulate(np.maximum.reduce(
                [np.abs(work), total, np.full_like(total, total[0]), dissipated]))
            bound = (np.maximum.accumulate(obs["shadow_correction"])
                     + (np.maximum.accumulate(obs["max_bond_strain"]) + 1e-12) * sc)
            status = as_str(f["parameters"].attrs.get("status", ""))
            if status == "completed":
                c.check(int(a["energy_balance_step"]) == int(step[-1]),
                        "energy_balance_step is not the last frame of a completed run")
                c.check(np.isclose(a["energy_balance_error"], e[-1], rtol=1e-9, atol=1e-30),
                        f"energy_balance_error {a['energy_balance_error']} != {e[-1]}")
                c.check(np.isclose(a["energy_balance_bound"], bound[-1], rtol=1e-9, atol=1e-30),
                        f"energy_balance_bound {a['energy_balance_bound']} != {bound[-1]}")
                met = bool(np.all(np.abs(e) <= bound))
                c.check(int(a["energy_balance_met"]) == int(met),
                        "energy_balance_met disagrees with the series")
            c.check(int(a["energy_balance_met"]) == 1 or status == "unstable",
                    f"the energy balance misses its bound: |e| = {a['energy_balance_max_error']:.3e} "
                    f"> {a['energy_balance_bound']:.3e}")

    series = check_series(c, f, doc, n, x0[:], g["box"], dt, steps, mdanalysis)

    if c.failures:
        print(f"check_h5md: {path}: {len(c.failures)} check(s) failed:", file=sys.stderr)
        for m in c.failures:
            print(f"  - {m}", file=sys.stderr)
        return 1
    gap = ""
    if len(obs) == len(OBSERVABLES):
        s = float(np.max(np.abs(obs["external_work"])))
        e = obs["total_energy"] + obs["dissipated_work"] - obs["external_work"]
        gap = f", energy gap <= {np.max(np.abs(e - e[0])) / s:.2e} of max work"
    print(
        f"check_h5md: {path}: ok: H5MD 1.1, {n} automata, {len(b)} bonds, {tf} frames of "
        f"{', '.join(fields)}, dt = {dt:.6e} s, status {status}{gap}; {series}"
    )
    return 0


def sample_count(steps, every):
    """Samples of a series: step 0, every `every` steps and the last step."""
    return steps // every + 1 + (1 if steps % every else 0)


def check_steps(c, key, step, time, every, steps, dt, count):
    c.check(step.shape == (count,), f"{key}/step has shape {step.shape}, expected ({count},)")
    c.check(time.shape == step.shape, f"{key}/time has shape {time.shape}")
    if step.shape != (count,) or count == 0:
        return
    want = np.arange(0, steps + 1, every)
    if want[-1] != steps:
        want = np.append(want, steps)
    c.check(np.array_equal(step, want), f"{key}/step is not 0, {every}, 2*{every}, ... {steps}")
    ref = step.astype(np.float64) * dt
    c.check(
        np.all(np.abs(time - ref) <= 1e-12 * np.maximum(ref, dt)),
        f"{key}/time != step * dt",
    )


FACES = ["x_min", "x_max", "y_min", "y_max", "z_min", "z_max"]


def expected_diagrams(doc, two_d=False):
    """{name: condition} of the loading diagrams the scenario asks for (docs/output.md)."""
    out = {}
    boundary = doc.get("boundary", {})
    for face in FACES:
        if two_d and face.startswith("z"):
            continue  # 2D models have no z faces
        spec = boundary.get(face, "free")
        cond = spec.get("type", "free") if isinstance(spec, dict) else spec
        if cond in ("free", "fixed", "velocity"):
            out[f"boundary_{face}"] = cond
    for k, load in enumerate(doc.get("load", [])):
        if load.get("type") == "velocity":
            out[f"load_{k}"] = "velocity"
    return out


def check_series(c, f, doc, n, x0, box, dt, steps, mdanalysis):
    """Probes and loading diagrams under /observables; returns a summary."""
    if doc is None:
        return "series not checked (no tomllib)"
    obs = f["observables"]
    derived = f["parameters/derived"]
    obs_every = int(derived["observables_every"][()])
    probes = doc.get("probe", [])
    names = [p["name"] for p in probes]
    two_d = int(f["particles/automata"].attrs.get("dimension_of_model", 3)) == 2
    diagrams = {} if mdanalysis else expected_diagrams(doc, two_d)
    known = set(OBSERVABLES) | set(names) | set(diagrams)
    extra = [k for k in obs if k not in known]
    c.check(not extra, f"unexpected groups in /observables: {extra}")
    edges = box["edges"][:]
    for p in probes:
        key = f"observables/{p['name']}"
        if not c.check(key in f, f"/{key} (probe) is missing"):
            continue
        o = f[key]
        c.check(as_str(o.attrs.get("type", "")) == p["type"], f"{key}@type is {o.attrs.get('type')!r}")
        every = int(o.attrs["every"])
        c.check(every >= 1, f"{key}@every is {every}")
        c.check(
            abs(float(o.attrs["interval"]) - every * dt) <= 1e-12 * every * dt,
            f"{key}@interval != every * dt",
        )
        if p["type"] == "points" and "interval" not in p:
            c.check(every == 1, f"{key}: a points probe without interval samples every step, not every {every}")
        auto = o["automaton"][:]
        m = len(auto)
        c.check(m > 0 and auto.min() >= 0 and auto.max() < n, f"{key}/automaton outside [0, {n})")
        c.check(np.array_equal(o["initial_position"][:], x0[auto]), f"{key}/initial_position != initial_position[automaton]")
        if p["type"] == "points" or (p["type"] == "line" and "n" in p):
            want = len(p["points"]) if p["type"] == "points" else int(p["n"])
            c.check(m == want, f"{key}: {m} receivers, expected {want}")
            pt, dist = o["point"][:], o["distance"][:]
            c.check(pt.shape == (m, 3) and dist.shape == (m,), f"{key}/point or distance has the wrong shape")
            c.check(
                np.allclose(np.linalg.norm(x0[auto] - pt, axis=1), dist, rtol=1e-12, atol=0),
                f"{key}/distance != |initial_position - point|",
            )
        if p["type"] == "plane":
            axis = "xyz".index(p["axis"])
            coord = float(o.attrs["layer_coordinate"])
            layer = np.flatnonzero(np.abs(x0[:, axis] - coord) <= 1e-9 * float(f["particles/automata"].attrs["size"]))
            c.check(np.array_equal(np.sort(auto), layer), f"{key}: the automata are not those of the layer at {coord}")
        fields = []
        for fl in p["fields"]:
            if fl not in fields:
                fields.append(fl)
        count = sample_count(steps, every)
        first = fields[0]
        dtype = np.float32 if p.get("precision") == "f32" else np.float64
        for fl in fields:
            ek = f"{key}/{fl}"
            if not c.check(ek in f, f"/{ek} is missing"):
                continue
            e = f[ek]
            comps = 6 if fl == "stress" else 3
            v = e["value"]
            c.check(v.shape == (count, m, comps), f"{ek}/value has shape {v.shape}, expected ({count}, {m}, {comps})")
            c.check(v.dtype == dtype, f"{ek}/value dtype {v.dtype}, expected {np.dtype(dtype)}")
            c.check(v.maxshape[0] is None and v.chunks is not None, f"{ek}/value is not chunked and extensible")
            unit = UNITS[fl]
            if not (unit == "m" and mdanalysis):
                c.check(as_str(v.attrs.get("unit", "")) == unit, f"{ek}/value@unit is {v.attrs.get('unit')!r}")
            c.check(as_str(e["time"].attrs.get("unit", "")) == "s", f"{ek}/time@unit is not 's'")
            c.check(np.all(np.isfinite(v[:])), f"{ek}/value has non-finite entries")
            if fl != first:
                c.check(e["step"] == o[f"{first}/step"], f"{ek}/step is not a hard link of {first}/step")
                c.check(e["time"] == o[f"{first}/time"], f"{ek}/time is not a hard link of {first}/time")
        if first in o:
            check_steps(c, key, o[f"{first}/step"][:], o[f"{first}/time"][:], every, steps, dt, count)
    count = sample_count(steps, obs_every)
    for name, cond in diagrams.items():
        key = f"observables/{name}"
        if not c.check(key in f, f"/{key} (loading diagram) is missing"):
            continue
        o = f[key]
        c.check(as_str(o.attrs.get("condition", "")) == cond, f"{key}@condition is {o.attrs.get('condition')!r}, expected {cond!r}")
        c.check(int(o.attrs["every"]) == obs_every, f"{key}@every != observables_every")
        auto = o["automaton"][:]
        c.check(len(auto) > 0 and auto.min() >= 0 and auto.max() < n, f"{key}/automaton outside [0, {n})")
        elements = ["displacement"] if cond == "free" else ["force", "displacement"]
        c.check(sorted(k for k in o if isinstance(o[k], h5py.Group)) == sorted(elements), f"{key} holds {list(o)}")
        for el in elements:
            if not c.check(el in o, f"/{key}/{el} is missing"):
                continue
            v = o[f"{el}/value"]
            c.check(v.shape == (count, 3), f"{key}/{el}/value has shape {v.shape}, expected ({count}, 3)")
            c.check(v.dtype == np.float64, f"{key}/{el}/value dtype {v.dtype}")
            unit = ("N m-1" if two_d else "N") if el == "force" else "m"
            if not (unit == "m" and mdanalysis):
                c.check(as_str(v.attrs.get("unit", "")) == unit, f"{key}/{el}/value@unit is {v.attrs.get('unit')!r}")
            c.check(np.all(np.isfinite(v[:])), f"{key}/{el}/value has non-finite entries")
            if el != elements[0]:
                c.check(o[f"{el}/step"] == o[f"{elements[0]}/step"], f"{key}/{el}/step is not a hard link")
        if elements[0] in o:
            check_steps(c, key, o[f"{elements[0]}/step"][:], o[f"{elements[0]}/time"][:], obs_every, steps, dt, count)
        if name.startswith("boundary_"):
            face = name[len("boundary_"):]
            axis = "xyz".index(face[0])
            # 2D: the face is a line per unit thickness, its "area" the in-plane edge × 1 m.
            others = [1 - axis] if two_d else [a for a in range(3) if a != axis]
            expected_area = float(np.prod([edges[a] for a in others]))
            area = o["area"]
            c.check(area.shape == (), f"{key}/area is not a scalar")
            c.check(as_str(area.attrs.get("unit", "")) == "m+2", f"{key}/area@unit is not 'm+2'")
            c.check(
                abs(float(area[()]) - expected_area) <= 1e-12 * float(area[()]),
                f"{key}/area != product of the box edges",
            )
            normal = np.zeros(3)
            normal[axis] = -1.0 if face.endswith("min") else 1.0
            c.check(np.array_equal(o["outward_normal"][:], normal), f"{key}/outward_normal is {o['outward_normal'][:]}")
    return f"{len(probes)} probes, {len(diagrams)} loading diagrams"


if __name__ == "__main__":
    sys.exit(main(sys.argv))
