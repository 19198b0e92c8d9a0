"""`mdca-tools`: one entry point for the post-processing tools of mdca output.

    mdca-tools figures RESULTS [--out DIR]        figures of the paper's experiments
    mdca-tools lamb-analysis RUN.h5 ...            the Lamb surface trace against theory
    mdca-tools validation ...                      the validation tables (docs/validation.md)
    mdca-tools convergence-record ...              the record of the Lamb convergence study
    mdca-tools lamb-convergence ...                the convergence study itself
    mdca-tools surface-laws ...                    the surface-law comparison
    mdca-tools traces RUN.h5 [PROBE] ...           time traces of a probe (CSV or figure)
    mdca-tools plot-plane RUN.h5 PROBE --out F     a map over a plane probe
    mdca-tools check-h5md RUN.h5                   the layout against H5MD 1.1

Reading a run from Python: `mdca_tools.open("run.h5")` (mdca_tools.reader).

Each command is the `main` of its module (`python -m mdca_tools.<module>` does the same);
the modules import h5py and matplotlib only when a command needs them, so `--help` works
with the base install (`pip install ./python`; the extras `[plot]`, `[validation]`, `[all]`
add them).
"""

import importlib
import sys

COMMANDS = {
    "figures": "figures",
    "lamb-analysis": "lamb_analysis",
    "validation": "validation",
    "convergence-record": "convergence_record",
    "lamb-convergence": "lamb_convergence",
    "surface-laws": "surface_laws",
    "traces": "traces",
    "plot-plane": "plot_plane",
    "check-h5md": "h5md_check",
}


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__.strip())
        return 0
    name = argv.pop(0)
    if name not in COMMANDS:
        print(f"mdca-tools: unknown command `{name}`; one of {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    module = importlib.import_module(f"mdca_tools.{COMMANDS[name]}")
    sys.argv = [f"mdca-tools {name}"] + argv
    result = module.main(argv)
    return 0 if result is None else result


if __name__ == "__main__":
    sys.exit(main())
