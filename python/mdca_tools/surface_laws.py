"""The Lamb convergence study under several laws at the surface, side by side (issue 9).

Each folder is the output of one `scripts/lamb-convergence --set ...` study (its
convergence.json, which records the law the runs used: boundary.surface, c_t, c_b). Prints a
markdown table per kind (point, slab): for every law and d the figures against the exact
solution, the point source's amplitude also against the exact trace at the automata's depth,
the orders over the sizes, and the issue's targets at d = 1.25 mm.

    python3 -m mdca_tools.surface_laws DIR [DIR ...] [--md FILE]
"""

import argparse
import json
import os

#: issue 9's targets at d = 1.25 mm (point source): (label, figure key, test)
TARGETS = [
    ("corr 5 cm ≥ 0.97", "corr5", lambda v: v >= 0.97),
    ("corr 10 cm ≥ 0.93", "corr10", lambda v: v >= 0.93),
    ("amp 5 cm within 5 %", "amp5", lambda v: abs(v - 1) <= 0.05),
    ("amp 5 cm within 5 % (exact at the automata's depth)", "amp5_depth", lambda v: abs(v - 1) <= 0.05),
    ("Δt 5 cm within 0.3 µs", "dt5", lambda v: abs(v) <= 0.3),
    ("Δt 10 cm within 0.3 µs", "dt10", lambda v: abs(v) <= 0.3),
    ("c(5-10) within 1 % of c_R", "speed_cR", lambda v: abs(v) <= 1.0),
]


def law_name(law, G):
    if not law:
        return "?"
    cb, ct = law["c_b"] / G, law["c_t"] / G
    moduli = "disc" if abs(cb - 1) < 1e-9 and abs(ct - 1) < 1e-9 else f"c_b = {cb:.3f} G, c_t = {ct:.3f} G"
    if abs(ct - 0.1406) < 2e-3:
        moduli = "bar" if abs(cb - 0.2164) < 2e-3 else f"bar c_t, c_b = {cb:.3f} G"
    return f"{law['surface']}, {moduli}"


def figures(run):
    rec5, rec10 = run["receivers"]["5"], run["receivers"]["10"]
    v5, v10 = rec5["vs_exact"], rec10["vs_exact"]
    ps = next(iter(run["pulse_speed"].values()))
    out = {"d": run["d"] * 1e3, "corr5": v5["corr"], "corr10": v10["corr"],
           "amp5": v5["amplitude_ratio"], "amp10": v10["amplitude_ratio"],
           "dt5": v5["arrival_error"] * 1e6, "dt10": v10["arrival_error"] * 1e6,
           "speed": ps["error_vs_exact_measure"] * 100, "speed_cR": ps["error_vs_cR"] * 100}
    if "vs_depth" in rec5:
        out["amp5_depth"] = rec5["vs_depth"]["amplitude_ratio"]
    return out


def load(folder):
    with open(os.path.join(folder, "convergence.json")) as fh:
        return json.load(fh)


def table(studies, kind):
    head = ["law", "d [mm]", "corr 5", "corr 10", "amp 5", "amp 5 / exact at depth", "amp 10",
            "Δt 5 [µs]", "Δt 10 [µs]", "c/c_ex − 1", "c/c_R − 1"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in studies:
        runs = sorted(s["results"].get(kind, []), key=lambda x: -x["d"])
        if not runs:
            continue
        name = law_name(s.get("law"), _G(s))
        for run in runs:
            f = figures(run)
            depth = f"{f['amp5_depth']:.3f}" if "amp5_depth" in f and kind == "point" else ""
            lines.append(f"| {name} | {f['d']:.4g} | {f['corr5']:.3f} | {f['corr10']:.3f} | {f['amp5']:.3f} | {depth} | "
                         f"{f['amp10']:.3f} | {f['dt5']:+.2f} | {f['dt10']:+.2f} | {f['speed']:+.2f} % | {f['speed_cR']:+.2f} % |")
        o = s["orders"].get(kind, {})

        def p(key):
            return f"{o[key]['p']:.2f}" if key in o else ""
        lines.append(f"| {name} | order p | {p('corr@5cm')} | {p('corr@10cm')} | {p('amplitude@5cm')} |  | "
                     f"{p('amplitude@10cm')} | {p('arrival@5cm')} | {p('arrival@10cm')} | {p('speed@5-10cm')} | "
                     f"{p('speed_vs_cR@5-10cm')} |")
    return "\n".join(lines)


def _G(study):
    m = study.get("material") or {}
    return m["rho"] * m["vs"] ** 2 if m else 1.0


def targets(studies):
    head = ["law"] + [t[0] for t in TARGETS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in studies:
        runs = [r for r in s["results"].get("point", []) if abs(r["d"] - 1.25e-3) < 1e-9]
        if not runs:
            continue
        f = figures(runs[0])
        cells = []
        for _, key, ok in TARGETS:
            v = f.get(key)
            cells.append("" if v is None else f"{v:.3g} {'yes' if ok(v) else 'no'}")
        lines.append(f"| {law_name(s.get('law'), _G(s))} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def report(folders):
    studies = [load(f) for f in folders]
    parts = ["#### Point source on the surface (the paper's set-up)", table(studies, "point"),
             "#### Line load on the periodic slab (plane Rayleigh wave)", table(studies, "slab"),
             "#### Issue 9's targets at d = 1.25 mm (point source)", targets(studies)]
    return "\n\n".join(parts) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python3 -m mdca_tools.surface_laws", description=__doc__.split("\n")[0])
    ap.add_argument("folders", nargs="+")
    ap.add_argument("--md", help="write the tables to this file too")
    a = ap.parse_args(argv)
    text = report(a.folders)
    print(text, end="")
    if a.md:
        with open(a.md, "w") as fh:
            fh.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
