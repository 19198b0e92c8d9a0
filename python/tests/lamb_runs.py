"""The reduced Lamb problem shared by test_lamb_simulation.py and test_lamb_packing.py: a
quarter block of 0.14 m with the paper's load (10 kN full-space vertical force, 5 us sine dome)
run to t = 20 us through the mdca binary, and its analysis (mdca_tools.lamb_analysis). Each
(mode, packing, d) runs once per test session."""

import os
import subprocess
import tempfile
import time
from functools import lru_cache
from pathlib import Path

from mdca_tools.lamb_analysis import LambRun, analyse

REPO = Path(__file__).resolve().parents[2]
MDCA = Path(os.environ.get("MDCA_BIN", REPO / "target" / "release" / "mdca"))

SCENARIO = """version = 1
title = "reduced Lamb problem, {packing}, rotation {mode}, d = {d} mm"
[specimen]
packing = "{packing}"
size = "{d} mm"
extent = ["0.14 m", "0.14 m", "0.14 m"]
[material]
density = "7800 kg/m^3"
vp = "5.95 km/s"
vs = "3.19 km/s"
[rotation]
mode = "{mode}"
[boundary]
x_min = "symmetry"
y_min = "symmetry"
[[load]]
type = "force"
at = [0, 0, 0]
amplitude = "10 kN"
direction = [0, 0, 1]
function = {{ type = "sine_dome", duration = "5 us" }}
[time]
end = "20 us"
courant = 0.2
[output]
file = "lamb.h5"
frames = 1
fields = ["position"]
"""

_WORK = tempfile.TemporaryDirectory(prefix="mdca-lamb-")


@lru_cache(maxsize=None)
def reduced_lamb(mode, packing="cubic", d="2.5"):
    """The analysis of one run (its wall time in "run_seconds")."""
    base = Path(_WORK.name) / f"{packing}_{mode}_{d}"
    scen = base.with_suffix(".toml")
    scen.write_text(SCENARIO.format(packing=packing, mode=mode, d=d))
    out = base.with_suffix(".h5")
    t0 = time.perf_counter()
    p = subprocess.run([str(MDCA), "run", str(scen), "-o", str(out), "--quiet", "--force"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, f"mdca run failed ({p.returncode}):\n{p.stdout}\n{p.stderr}"
    wall = time.perf_counter() - t0
    with LambRun(str(out)) as run:
        res = analyse(run, -1, receivers=False)
    out.unlink()
    res["run_seconds"] = wall
    return res
