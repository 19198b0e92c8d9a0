"""A map of one component over a plane probe of an mdca run, at one time.

    mdca-tools plot-plane RUN.h5 PROBE [--element displacement] [--component z]
                          [--time 10us | --sample K] --out plane.png

The automata of the plane are drawn at their initial positions, coloured by the value.
Needs matplotlib (`pip install ./python[plot]`).
"""

import argparse
import sys

import numpy as np

from .traces import component_index

TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}


def seconds(text):
    for unit in sorted(TIME_UNITS, key=len, reverse=True):
        if text.endswith(unit):
            return float(text[: -len(unit)]) * TIME_UNITS[unit]
    return float(text)


def main(argv=None):
    p = argparse.ArgumentParser(prog="mdca-tools plot-plane", description=__doc__.split("\n")[0])
    p.add_argument("run")
    p.add_argument("probe")
    p.add_argument("--element", help="element of the probe (default: its first)")
    p.add_argument("--component", default="z")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--time", help="time of the sample, e.g. 10us (the nearest sample; default the last)")
    g.add_argument("--sample", type=int, help="index of the sample")
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)

    from .reader import open as open_run

    with open_run(a.run) as run:
        s = run.probes.get(a.probe)
        if s is None or s.attrs.get("type") != "plane":
            planes = [n for n, q in run.probes.items() if q.attrs.get("type") == "plane"]
            raise SystemExit(f"{a.run}: {a.probe!r} is not a plane probe; planes: {', '.join(planes) or 'none'}")
        element = a.element or next(iter(s.elements))
        q = s[element]
        k = component_index(a.component, q.value.shape[2])
        if a.sample is not None:
            j = a.sample
        elif a.time is not None:
            j = int(np.argmin(np.abs(s.time - seconds(a.time))))
        else:
            j = len(s.time) - 1
        axis = "xyz".index(s.attrs["axis"])
        u, v = [c for c in range(3) if c != axis]
        x0 = s.fixed["initial_position"].value
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 5))
        sc = ax.scatter(x0[:, u] * 1e3, x0[:, v] * 1e3, c=q.value[j, :, k], s=12, cmap="RdBu_r")
        fig.colorbar(sc, label=f"{element} {a.component} ({q.unit})")
        ax.set_xlabel(f"{'xyz'[u]} (mm)")
        ax.set_ylabel(f"{'xyz'[v]} (mm)")
        ax.set_aspect("equal")
        ax.set_title(f"{a.probe} at t = {s.time[j] * 1e6:.3g} us")
        fig.tight_layout()
        fig.savefig(a.out, dpi=150)
        print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
