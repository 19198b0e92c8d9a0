"""Time traces of a probe of an mdca run, as CSV or a figure.

    mdca-tools traces RUN.h5                         list the probes and their elements
    mdca-tools traces RUN.h5 PROBE [--element velocity] [--component z] [--out traces.png]

One column (or curve) per sampled automaton: time in s, then the chosen component of the
element in its unit. Without --out the CSV goes to standard output; an --out ending in .csv
writes it there, any other name a figure (needs matplotlib: `pip install ./python[plot]`).
"""

import argparse
import sys

COMPONENTS = {"x": 0, "y": 1, "z": 2, "xx": 0, "yy": 1, "zz": 2, "xy": 3, "xz": 4, "yz": 5}


def component_index(name, comps):
    if name.isdigit():
        k = int(name)
    elif name in COMPONENTS:
        k = COMPONENTS[name]
    else:
        raise SystemExit(f"--component {name}: one of {', '.join(COMPONENTS)} or an index")
    if k >= comps:
        raise SystemExit(f"--component {name}: the element has {comps} components")
    return k


def describe(run):
    lines = []
    for kind, table in (("probe", run.probes), ("diagram", run.diagrams)):
        for name, s in table.items():
            elements = ", ".join(f"{e} [{q.unit}]" for e, q in s.elements.items())
            lines.append(f"{kind} {name}: {len(s.time)} samples; {elements}")
    return "\n".join(lines) or "no probes or diagrams"


def main(argv=None):
    p = argparse.ArgumentParser(prog="mdca-tools traces", description=__doc__.split("\n")[0])
    p.add_argument("run")
    p.add_argument("probe", nargs="?")
    p.add_argument("--element", help="element of the probe (default: its first)")
    p.add_argument("--component", default="z", help="x, y, z (vectors), xx ... yz (stress) or an index")
    p.add_argument("--out", help="a .csv file, or a figure (.png, .pdf)")
    a = p.parse_args(argv)

    from .reader import open as open_run

    with open_run(a.run) as run:
        if a.probe is None:
            print(describe(run))
            return 0
        series = run.probes.get(a.probe) or run.diagrams.get(a.probe)
        if series is None:
            raise SystemExit(f"{a.run}: no probe or diagram {a.probe!r}\n{describe(run)}")
        element = a.element or next(iter(series.elements))
        q = series[element]
        values = q.value if q.value.ndim == 3 else q.value[:, None, :]
        k = component_index(a.component, values.shape[2])
        rows = values[:, :, k]
        header = ["time_s"] + [f"{element}_{a.component}_{j}" for j in range(rows.shape[1])]
        if a.out is None or a.out.endswith(".csv"):
            out = sys.stdout if a.out is None else open(a.out, "w")
            out.write(",".join(header) + "\n")
            for t, row in zip(series.time, rows):
                out.write(",".join([repr(float(t))] + [repr(float(v)) for v in row]) + "\n")
            if a.out is not None:
                out.close()
            return 0
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 4))
        ax.plot(series.time * 1e6, rows, lw=0.8)
        ax.set_xlabel("time (us)")
        ax.set_ylabel(f"{element} {a.component} ({q.unit})")
        ax.set_title(f"{a.probe}: {rows.shape[1]} automata")
        fig.tight_layout()
        fig.savefig(a.out, dpi=150)
        print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
