"""The committed record of the Lamb convergence studies, and the blocks of docs/validation.md
made from it (issue 10: every number of the document comes from a run of the same commit).

    python3 -m mdca_tools.convergence_record record RESULTS [--out validation/convergence.json]
    python3 -m mdca_tools.convergence_record table validation/convergence.json (--update|--check) DOC

`record` gathers the analyses (convergence.json) that `scripts/lamb-convergence` wrote under
RESULTS (default results/):

    RESULTS/convergence/            --long: point, buried, slab at d = 2.5 … 0.833 mm
    RESULTS/convergence/far/        --far --kinds point,slab: the receiver at 15 cm
    RESULTS/surface/<law>/          --kinds point,slab --set …: one study per surface law

and writes them with the commit and the date of the runs. `scripts/lamb-convergence --record`
runs every study and then this. `table` rewrites (or checks, in CI) the generated blocks.
"""

import argparse
import datetime
import json
import os
import subprocess
import sys

from . import lamb_convergence as lc
from . import surface_laws

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
LAWS = ("paper", "completed", "paper_bar", "completed_bar", "completed_cb01")
MM = 1e-3


def _git(*args):
    try:
        return subprocess.run(["git", *args], capture_output=True, text=True, check=True, cwd=ROOT).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return ""


def _relative(o):
    """The study with the machine's paths made relative to the repository."""
    if isinstance(o, dict):
        return {k: _relative(v) for k, v in o.items()}
    if isinstance(o, list):
        return [_relative(v) for v in o]
    if isinstance(o, str):
        return o.replace(ROOT + os.sep, "")
    return o


def _load(folder):
    path = os.path.join(folder, "convergence.json")
    if not os.path.exists(path):
        raise SystemExit(f"convergence_record: {path} is missing: run scripts/lamb-convergence for it")
    with open(path) as fh:
        return _relative(json.load(fh))


def record(results, out):
    studies = {"near": _load(os.path.join(results, "convergence")),
               "far": _load(os.path.join(results, "convergence", "far"))}
    for law in LAWS:
        studies[f"law:{law}"] = _load(os.path.join(results, "surface", law))
    commit = _git("rev-parse", "HEAD")
    if _git("status", "--porcelain", "--untracked-files=no"):
        commit += " (with uncommitted changes)"
    env = {"commit": commit, "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
           "threads": 2, "studies": studies}
    with open(out, "w") as fh:
        json.dump(env, fh, indent=None, separators=(",", ":"), ensure_ascii=False)
        fh.write("\n")
    return env


def _wall(study):
    return sum(float(m["wall_s"]) for m in study["runs"].values() if m.get("wall_s"))


def _run(study, kind, d):
    for x in study["results"].get(kind, []):
        if abs(x["d"] - d) < 1e-9:
            return x
    raise KeyError(f"no {kind} run at d = {d * 1e3:.4g} mm in the record")


def facts(env):
    """The figures that the prose of the convergence section quotes, as generated sentences."""
    near, far = env["studies"]["near"], env["studies"]["far"]
    ds = sorted({x["d"] for x in near["results"]["point"]}, reverse=True)
    d0, d1 = ds[0], ds[-1]
    p0, p1 = _run(near, "point", d0), _run(near, "point", d1)
    b0, b1 = _run(near, "buried", d0), _run(near, "buried", d1)
    s0 = _run(near, "slab", d0)

    def lat(x, key):
        vals = [x["receivers"][r]["vs_lattice"][key] for r in ("5", "10")]
        return min(vals), max(vals)

    def rng(a, fmt):
        return f"{a[0]:{fmt}}–{a[1]:{fmt}}" if f"{a[0]:{fmt}}" != f"{a[1]:{fmt}}" else f"{a[0]:{fmt}}"

    def ps(x):
        return x["pulse_speed"]["5-10"]

    L = []
    c0, a0 = lat(p0, "corr"), lat(p0, "amplitude_ratio")
    c1, a1 = lat(p1, "corr"), lat(p1, "amplitude_ratio")
    L.append(f"* The point-source runs follow their lattice prediction to correlation {rng(c0, '.3f')} and "
             f"amplitude {rng(a0, '.3f')} at d = {d0 / MM:.4g} mm, and to correlation {rng(c1, '.3f')} and "
             f"amplitude {rng(a1, '.3f')} at d = {d1 / MM:.4g} mm (5 and 10 cm); their pulse speed differs "
             f"from the prediction's by {(ps(p0)['sim']['speed'] / ps(p0)['lattice']['speed'] - 1) * 100:+.2f} % "
             f"and {(ps(p1)['sim']['speed'] / ps(p1)['lattice']['speed'] - 1) * 100:+.2f} %.")
    r5 = {k: p0["receivers"]["5"][f"{k}_vs_exact"] for k in ("lattice_dispersion", "lattice_amplitude", "depth")}
    L.append(f"* At d = {d0 / MM:.4g} mm and 5 cm the lattice dispersion alone gives amplitude "
             f"{r5['lattice_dispersion']['amplitude_ratio']:.3f} and arrival "
             f"{r5['lattice_dispersion']['arrival_error'] * 1e6:+.2f} µs, the surface amplitude alone "
             f"{r5['lattice_amplitude']['amplitude_ratio']:.3f} and "
             f"{r5['lattice_amplitude']['arrival_error'] * 1e6:+.2f} µs; the exact trace at the depth of the "
             f"source and the receivers would have amplitude {r5['depth']['amplitude_ratio']:.3f} (the depth "
             f"raises the peak, so it does not explain the shortfall).")
    amp = [(x["receivers"]["5"]["vs_exact"]["amplitude_ratio"], y["receivers"]["5"]["vs_exact"]["amplitude_ratio"])
           for x, y in ((b0, p0), (b1, p1))]
    spd = max(abs(ps(b)["error_vs_exact_measure"] - ps(p)["error_vs_exact_measure"]) for b, p in ((b0, p0), (b1, p1)))
    L.append(f"* The buried source gives peak {amp[0][0]:.3f} against {amp[0][1]:.3f} of the surface source at "
             f"5 cm and d = {d0 / MM:.4g} mm ({amp[1][0]:.3f} against {amp[1][1]:.3f} at {d1 / MM:.4g} mm), "
             f"and the same pulse speed to {spd * 100:.2f} percentage points: the loaded surface automata are "
             "not the cause.")
    L.append(f"* Pulse-speed excess at d = {d0 / MM:.4g} mm: point source "
             f"{ps(p0)['error_vs_exact_measure'] * 100:+.2f} %, slab {ps(s0)['error_vs_exact_measure'] * 100:+.2f} %; "
             f"their lattice predictions {ps(p0)['lattice_vs_exact_measure'] * 100:+.2f} % and "
             f"{ps(s0)['lattice_vs_exact_measure'] * 100:+.2f} %. From peak to peak: point "
             f"{ps(p0)['peak_to_peak']['error_vs_exact_measure'] * 100:+.2f} %, slab "
             f"{ps(s0)['peak_to_peak']['error_vs_exact_measure'] * 100:+.2f} %.")
    pr = near["prediction"]["point"]
    rows = pr["rows"]

    def first_d(pred):
        """The largest d below which every d of the prediction meets the target."""
        best = None
        for x in sorted(rows, key=lambda x: x["d"]):
            if not pred(x):
                break
            best = x["d"]
        return "beyond the smallest d of the prediction" if best is None else f"d ≤ {best / MM:.3g} mm"

    def rec(x, r):
        return x["receivers"][r]["vs_exact"]

    L.append("* With the paper's law, the lattice prediction continued to small d meets the correlation targets "
             f"(0.97 / 0.93) for {first_d(lambda x: rec(x, '5')['corr'] >= 0.97 and rec(x, '10')['corr'] >= 0.93)}, "
             f"the pulse speed within 1 % for {first_d(lambda x: abs(x['pulse_speed']['5-10']['error_vs_exact_measure']) <= 0.01)}, "
             f"the arrival within 0.3 µs for {first_d(lambda x: abs(rec(x, '5')['arrival_error']) <= 0.3e-6 and abs(rec(x, '10')['arrival_error']) <= 0.3e-6)}; "
             f"its peak at 5 cm reaches {max(rec(x, '5')['amplitude_ratio'] for x in rows):.3f} of the exact one "
             f"on the way. Its pulse-speed order over the three smallest d is {pr['orders']['speed@5-10cm']['p_smallest3']:.2f}.")
    f15 = [x["receivers"]["15"]["vs_exact"]["amplitude_ratio"] for x in far["results"]["point"]]
    d5 = max(abs(_run(far, "point", x["d"])["receivers"][r]["vs_exact"]["corr"]
                 - _run(near, "point", x["d"])["receivers"][r]["vs_exact"]["corr"])
             for x in far["results"]["point"] for r in ("5", "10"))
    L.append(f"* The larger box reproduces the correlations of the small box at 5 and 10 cm to {d5:.1e} (no "
             f"reflection reaches them in the small box); at 15 cm the point source reaches "
             f"{max(f15):.3f} of the exact peak at its finest d.")
    walls = ", ".join(f"{name} {_wall(s) / 60:.1f} min" for name, s in env["studies"].items())
    L.append(f"* Wall time of the runs ({env['threads']} threads, one run at a time): {walls}.")
    return "\n".join(L) + "\n"


def blocks(env):
    """{block name: generated text} for docs/validation.md."""
    near, far = env["studies"]["near"], env["studies"]["far"]
    laws = [env["studies"][f"law:{law}"] for law in LAWS]
    head = f"Runs at commit `{env['commit']}` on {env['date']}.\n\n"
    ds = sorted({x["d"] for x in near["results"]["point"]}, reverse=True)
    return {
        "convergence-runs": head + lc.runs_table(near),
        "convergence-far": lc.far_table(far),
        "convergence-effects-point": lc.effects_table(near, "point", sizes=(ds[0], ds[2], ds[-1])),
        "convergence-effects-slab": lc.effects_table(near, "slab", sizes=(ds[0], ds[-1])),
        "convergence-prediction-point": lc.prediction_table(near, "point"),
        "convergence-prediction-slab": lc.prediction_table(near, "slab"),
        "convergence-facts": facts(env),
        "surface-laws-point": surface_laws.table(laws, "point") + "\n",
        "surface-laws-slab": surface_laws.table(laws, "slab") + "\n",
        "surface-laws-targets": surface_laws.targets(laws) + "\n",
    }


def _header(name):
    return (f"<!-- BEGIN {name}: generated from validation/convergence.json by `python3 -m "
            "mdca_tools.convergence_record table validation/convergence.json --update docs/validation.md`; "
            "CI fails when it differs -->")


def transform(doc, env):
    from .validation import replace_block
    for name, text in blocks(env).items():
        doc = replace_block(doc, name, _header(name), text)
    return doc


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python3 -m mdca_tools.convergence_record", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record", help="gather the studies under RESULTS into the record")
    r.add_argument("results", nargs="?", default=os.path.join(ROOT, "results"))
    r.add_argument("--out", default=os.path.join(ROOT, "validation", "convergence.json"))
    t = sub.add_parser("table", help="the generated blocks of docs/validation.md")
    t.add_argument("record")
    g = t.add_mutually_exclusive_group(required=True)
    g.add_argument("--update", metavar="DOC")
    g.add_argument("--check", metavar="DOC")
    a = ap.parse_args(argv)
    if a.cmd == "record":
        env = record(a.results, a.out)
        print(f"wrote {a.out}: {len(env['studies'])} studies at {env['commit']}")
        return 0
    from .validation import _update_or_check
    with open(a.record) as fh:
        env = json.load(fh)
    path = a.update or a.check
    return _update_or_check(path, lambda doc: transform(doc, env), bool(a.update), a.record,
                            f"python3 -m mdca_tools.convergence_record table {a.record} --update {path}")


if __name__ == "__main__":
    sys.exit(main())
