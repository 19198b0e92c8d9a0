"""Reading mdca output files: `mdca_tools.open("run.h5")`.

    import mdca_tools
    with mdca_tools.open("run.h5") as run:
        run.times                       # frame times, s
        f = run.frame_at(2e-6)          # the frame nearest to t = 2 us
        f.time, f.step, f["velocity"]   # a Quantity: .value (numpy, SI) and .unit
        run.observables["kinetic_energy"].value
        probe = run.probes["surface"]   # a Series: .time, .step, elements, fixed data
        probe["velocity"].value         # [samples, automata, 3]
        run.diagrams["boundary_z_min"]["displacement"]

Every value comes in SI with its unit string, as the file stores it; the lengths of a file
written with `output.mdanalysis_compat` (nanometres) are converted back to metres. Needs
h5py (`pip install ./python[analysis]`).
"""

from dataclasses import dataclass, field

import numpy as np

# The length units a file may carry, in metres.
LENGTH_SCALE = {"m": 1.0, "nm": 1e-9}


def text(value):
    """An attribute as str (fixed-length strings read as bytes)."""
    if isinstance(value, bytes):
        return value.decode("ascii", "replace")
    if isinstance(value, np.ndarray):
        return [text(v) for v in value]
    return value if isinstance(value, str) else str(value)


@dataclass
class Quantity:
    """Values in SI and the unit string of H5MD's units module ("m s-1", "Pa", "" for none)."""

    value: np.ndarray
    unit: str

    def __array__(self, dtype=None, copy=None):
        return np.asarray(self.value, dtype=dtype)

    def __repr__(self):
        return f"Quantity(shape={np.shape(self.value)}, unit={self.unit!r})"


def quantity(ds, index=()):
    """A dataset (or part of it) as a Quantity in SI."""
    unit = text(ds.attrs.get("unit", ""))
    value = ds[index] if index != () else ds[()]
    if unit in LENGTH_SCALE and unit != "m":
        return Quantity(np.asarray(value, dtype=float) * LENGTH_SCALE[unit], "m")
    return Quantity(np.asarray(value), unit)


@dataclass
class Frame:
    """One output frame: the per-automaton fields at one step."""

    index: int
    step: int
    time: float
    _group: object = field(repr=False)
    fields: list = field(default_factory=list)

    def __getitem__(self, name):
        if name not in self.fields:
            raise KeyError(f"no field {name!r} in the frames; they hold {', '.join(self.fields)}")
        return quantity(self._group[name]["value"], self.index)

    def __getattr__(self, name):
        if name.startswith("_") or name not in self.fields:
            raise AttributeError(name)
        return self[name]


@dataclass
class Series:
    """A probe, a loading diagram or an energy: its own sampling (time, step), its
    time-dependent elements (`series["velocity"]`) and its fixed data (`series.fixed`)."""

    name: str
    attrs: dict
    time: np.ndarray
    step: np.ndarray
    elements: dict
    fixed: dict

    def __getitem__(self, name):
        try:
            return self.elements[name]
        except KeyError:
            raise KeyError(
                f"{self.name} has no element {name!r}; it has {', '.join(self.elements)}"
            ) from None

    @property
    def value(self):
        """The values of a series with one element (an energy)."""
        if len(self.elements) != 1:
            raise AttributeError(f"{self.name} has the elements {', '.join(self.elements)}")
        return next(iter(self.elements.values())).value

    @property
    def unit(self):
        if len(self.elements) != 1:
            raise AttributeError(f"{self.name} has the elements {', '.join(self.elements)}")
        return next(iter(self.elements.values())).unit


def read_series(name, group):
    import h5py

    elements, fixed = {}, {}
    time = step = None
    if "value" in group and isinstance(group["value"], h5py.Dataset):
        elements["value"] = quantity(group["value"])
        time, step = group["time"][()], group["step"][()]
    for key, item in group.items():
        if isinstance(item, h5py.Group) and "value" in item:
            elements[key] = quantity(item["value"])
            if time is None:
                time, step = item["time"][()], item["step"][()]
        elif isinstance(item, h5py.Dataset) and key not in ("value", "time", "step"):
            fixed[key] = quantity(item)
    attrs = {}
    for k, v in group.attrs.items():
        attrs[k] = v if isinstance(v, h5py.Reference) else text(v)
    return Series(name, attrs, np.asarray(time), np.asarray(step), elements, fixed)


class Run:
    """An open mdca output file (see the module's doc)."""

    def __init__(self, path):
        import h5py

        self.path = path
        self.file = h5py.File(path, "r")
        creator = self.file.get("h5md/creator")
        if creator is None or text(creator.attrs.get("name", "")) != "mdca":
            self.file.close()
            raise ValueError(f"{path}: not an mdca output file (no /h5md/creator@name = mdca)")
        self.automata = self.file["particles/automata"]
        self.fields = [
            k for k, v in self.automata.items() if isinstance(v, h5py.Group) and "value" in v and k != "box"
        ]
        clock = self.automata[self.fields[0]] if self.fields else None
        self.times = clock["time"][()] if clock is not None else np.zeros(0)
        self.steps = clock["step"][()] if clock is not None else np.zeros(0, dtype=int)
        n = min([len(self.times)] + [self.automata[f]["value"].shape[0] for f in self.fields])
        self.times, self.steps = self.times[:n], self.steps[:n]
        params = self.file["parameters"]
        self.status = text(params.attrs.get("status", ""))
        self.title = text(params.attrs.get("title", ""))
        self.scenario = text(params["scenario_effective"][()])
        self.derived = {k: quantity(v) for k, v in params["derived"].items()}
        self.observables, self.probes, self.diagrams = {}, {}, {}
        for name, g in self.file.get("observables", {}).items():
            s = read_series(name, g)
            if "type" in s.attrs:
                self.probes[name] = s
            elif "face" in s.attrs or "condition" in s.attrs:
                self.diagrams[name] = s
            else:
                self.observables[name] = s

    @property
    def n_automata(self):
        return self.automata["initial_position"].shape[0]

    @property
    def initial_position(self):
        return quantity(self.automata["initial_position"])

    @property
    def frames(self):
        return [self.frame(k) for k in range(len(self.times))]

    def frame(self, index):
        if not -len(self.times) <= index < len(self.times):
            raise IndexError(f"frame {index}: the file has {len(self.times)} frames")
        index %= len(self.times)
        return Frame(index, int(self.steps[index]), float(self.times[index]), self.automata, self.fields)

    def frame_at(self, time):
        """The frame nearest to `time` (s)."""
        if len(self.times) == 0:
            raise IndexError(f"{self.path} holds no frame")
        return self.frame(int(np.argmin(np.abs(self.times - time))))

    def close(self):
        self.file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self):
        return (
            f"<mdca run {self.path!r}: {self.n_automata} automata, {len(self.times)} frames of "
            f"{', '.join(self.fields)}; probes {', '.join(self.probes) or 'none'}; status {self.status}>"
        )


def open(path):  # noqa: A001 - the name users expect: mdca_tools.open("run.h5")
    """Open an mdca output file for reading (a `Run`; use it in a `with` block)."""
    return Run(path)
