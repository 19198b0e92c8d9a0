"""Check a file against the H5MD 1.1 specification (https://nongnu.org/h5md/h5md.html).

    mdca-tools check-h5md run.h5 [--mdanalysis]

What is checked, with the section of the specification:
* /h5md: `version` Integer[2] = 1.1; `author/name`, `creator/name` and `creator/version`
  scalar fixed-length strings (H5MD root level).
* /h5md/modules/units: `version` Integer[2], `system` a fixed-length string (units module).
* /particles/<group>/box: `dimension` a scalar Integer, `boundary` fixed-length String[D] of
  "periodic" or "none"; `edges` Float[D] or a time-dependent element of Float[D] (box
  specification).
* Every H5MD element in /particles and /observables: a dataset, or a time-dependent group
  with `value` and `step` (Integer, of the length of value's first axis, or scalar) and an
  optional `time` (Float, same length) (time-dependent data).
* `unit` attributes: scalar fixed-length strings of unit factors separated by spaces
  (units module); in a file written for MDAnalysis (`--mdanalysis`) variable-length strings
  are accepted, because MDAnalysis' reader needs them.
* Lists of particles and tuples (/connectivity, the `automaton` lists of the probes):
  Integer data with a `particles_group` attribute that is an object reference to a group of
  /particles, every index inside it (storage of particles and tuples lists).

Exit 0 when the file conforms, 1 with one line per departure otherwise. Needs h5py.
"""

import argparse
import re
import sys

import numpy as np

UNIT_FACTOR = re.compile(r"^([0-9.eE+-]+|[A-Za-z]+([+-]?[0-9]+)?)$")


class Report:
    def __init__(self):
        self.problems = []

    def require(self, ok, where, what):
        if not ok:
            self.problems.append(f"{where}: {what}")
        return ok


def is_fixed_string(h5py, obj, name):
    tid = h5py.h5a.open(obj.id, name.encode()).get_type()
    return isinstance(tid, h5py.h5t.TypeStringID) and not tid.is_variable_str()


def check_string_attr(h5py, r, obj, name, *, optional=False, vlen_ok=False, shape=()):
    where = f"{obj.name}@{name}"
    if name not in obj.attrs:
        return optional or r.require(False, where, "missing")
    tid = h5py.h5a.open(obj.id, name.encode()).get_type()
    if not r.require(isinstance(tid, h5py.h5t.TypeStringID), where, "not a string"):
        return False
    if not vlen_ok:
        r.require(not tid.is_variable_str(), where, "a variable-length string; H5MD asks for fixed-length")
    got = h5py.h5a.open(obj.id, name.encode()).shape
    return r.require(got == shape, where, f"shape {got}, expected {shape}")


def check_unit(h5py, r, obj, vlen_ok):
    if "unit" not in obj.attrs:
        return
    if check_string_attr(h5py, r, obj, "unit", vlen_ok=vlen_ok):
        unit = obj.attrs["unit"]
        unit = unit.decode() if isinstance(unit, bytes) else str(unit)
        r.require(
            all(UNIT_FACTOR.match(f) for f in unit.split(" ")) if unit else False,
            f"{obj.name}@unit",
            f"{unit!r} is not a list of unit factors",
        )


def check_element(h5py, r, obj, vlen_ok):
    """An H5MD element: a dataset, or a group with value, step and time."""
    if isinstance(obj, h5py.Dataset):
        check_unit(h5py, r, obj, vlen_ok)
        return
    if not r.require("value" in obj and "step" in obj, obj.name, "a time-dependent element needs value and step"):
        return
    value, step = obj["value"], obj["step"]
    r.require(np.issubdtype(step.dtype, np.integer), step.name, "step is not Integer")
    if step.shape != ():
        r.require(len(step.shape) == 1, step.name, "step is not one-dimensional")
        r.require(
            value.shape[:1] == step.shape,
            value.name,
            f"{value.shape[0]} values for {step.shape[0]} steps",
        )
    if "time" in obj:
        time = obj["time"]
        r.require(np.issubdtype(time.dtype, np.floating), time.name, "time is not Float")
        r.require(time.shape == step.shape, time.name, "time and step differ in shape")
        check_unit(h5py, r, time, vlen_ok)
    check_unit(h5py, r, value, vlen_ok)


def check_list(h5py, f, r, ds):
    """A list of particles or tuples with its particles_group reference."""
    where = f"{ds.name}@particles_group"
    r.require(np.issubdtype(ds.dtype, np.integer), ds.name, "a particle list is not Integer")
    if not r.require("particles_group" in ds.attrs, where, "missing"):
        return
    ref = ds.attrs["particles_group"]
    if not r.require(isinstance(ref, h5py.Reference) and bool(ref), where, "not an object reference"):
        return
    target = f[ref]
    if not r.require(
        isinstance(target, h5py.Group) and target.name.startswith("/particles/"),
        where,
        f"refers to {target.name}, not a group of /particles",
    ):
        return
    n = None
    for name in ("id", "mass", "initial_position"):
        if name in target:
            n = target[name].shape[0]
            break
    if n is not None and ds.size:
        data = ds[()]
        r.require(
            data.min() >= 0 and data.max() < n,
            ds.name,
            f"indices outside 0..{n - 1} of {target.name}",
        )


def check(path, mdanalysis=False):
    """The departures of the file at `path` from H5MD 1.1 (an empty list: it conforms)."""
    import h5py

    r = Report()
    with h5py.File(path, "r") as f:
        if not r.require("h5md" in f, "/", "no /h5md group"):
            return r.problems
        h5md = f["h5md"]
        version = h5md.attrs.get("version")
        r.require(
            version is not None and list(np.asarray(version)) == [1, 1],
            "/h5md@version",
            f"{version!r}, expected [1, 1]",
        )
        for group, names in (("author", ["name"]), ("creator", ["name", "version"])):
            if r.require(group in h5md, f"/h5md/{group}", "missing"):
                for name in names:
                    check_string_attr(h5py, r, h5md[group], name)
        if "author" in h5md:
            check_string_attr(h5py, r, h5md["author"], "email", optional=True)
        if "modules/units" in h5md:
            units = h5md["modules/units"]
            r.require(len(np.asarray(units.attrs.get("version", []))) == 2, units.name + "@version", "not Integer[2]")
            check_string_attr(h5py, r, units, "system")

        for name, g in f.get("particles", {}).items():
            if not r.require("box" in g, g.name, "no box group"):
                continue
            box = g["box"]
            dim = box.attrs.get("dimension")
            r.require(dim is not None and np.asarray(dim).shape == () and int(dim) in (1, 2, 3), box.name + "@dimension", f"{dim!r}")
            d = int(dim) if dim is not None else 3
            if check_string_attr(h5py, r, box, "boundary", shape=(d,)):
                values = [v.decode() if isinstance(v, bytes) else str(v) for v in box.attrs["boundary"]]
                r.require(all(v in ("periodic", "none") for v in values), box.name + "@boundary", f"{values}")
            if "edges" in box:
                e = box["edges"]
                check_element(h5py, r, e, mdanalysis)
                shape = e.shape if isinstance(e, h5py.Dataset) else e["value"].shape[1:]
                r.require(shape in ((d,), (d, d)), e.name, f"edges of shape {shape} in {d} dimensions")
            for key, item in g.items():
                if key != "box":
                    check_element(h5py, r, item, mdanalysis)

        for name, item in f.get("observables", {}).items():
            if isinstance(item, h5py.Dataset) or "value" in item:
                check_element(h5py, r, item, mdanalysis)
                continue
            # A group of elements (a probe): each member is an element.
            for key, sub in item.items():
                check_element(h5py, r, sub, mdanalysis)
                if key == "automaton":
                    check_list(h5py, f, r, sub)

        for name, ds in f.get("connectivity", {}).items():
            if isinstance(ds, h5py.Dataset):
                check_list(h5py, f, r, ds)
                r.require(ds.ndim == 2, ds.name, "a tuples list is not two-dimensional")
                if ds.ndim == 2 and ds.size:
                    pairs = ds[()]
                    r.require(
                        not np.any(pairs[:, 0] == pairs[:, 1]),
                        ds.name,
                        "holds a pair of a particle with itself",
                    )
    return r.problems


def main(argv=None):
    p = argparse.ArgumentParser(prog="mdca-tools check-h5md", description=__doc__.split("\n")[0])
    p.add_argument("file")
    p.add_argument("--mdanalysis", action="store_true", help="accept the variable-length unit strings of the MDAnalysis mode")
    a = p.parse_args(argv)
    problems = check(a.file, mdanalysis=a.mdanalysis)
    for line in problems:
        print(line)
    if not problems:
        print(f"{a.file}: conforms to H5MD 1.1")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
