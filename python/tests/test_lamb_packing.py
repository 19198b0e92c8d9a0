"""Packing independence of the Lamb response (reduced size, in CI): the cubic and the FCC
packing with own rotation have the same long-wave limit (the isotropic elastic half-space), so
the difference of their responses is a lattice effect and must shrink when d is refined.

Quarter blocks of 0.14 m (as tests/test_lamb_simulation.py), the paper's load, t = 20 us, at
d = 5 mm and 2.5 mm: four runs, about 25 s, and their analysis (mdca_tools.lamb_analysis).

What is asserted, and why:
* P peak on the axis and S peak at 45°: body waves, whose lattice dispersion is second order
  in kd on both packings, so FCC − cubic falls by about 4 when d halves. The peak positions
  are fitted on samples d apart (about ±0.1 d of scatter), so the test asks a factor of 1.5
  (measured 3.0 for P and 2.0 for S).
* The Rayleigh pulse's peak position and amplitude: the free surface of the paper's law has a
  first-order error (docs/validation.md, "Convergence of the Lamb surface response"), and the
  pulse is 3 automata long at d = 5 mm, so the test asks only that the difference shrinks
  (measured by 1.5 for the position and the amplitude).
* A wrong modulus on one packing would leave a difference that does not shrink: 10 % on G
  moves the S peak by 5 % of its radius, 2.8 mm at both resolutions.
"""

import os
import subprocess
from functools import lru_cache
from pathlib import Path

import pytest

from mdca_tools.lamb_analysis import LambRun, analyse

REPO = Path(__file__).resolve().parents[2]
MDCA = Path(os.environ.get("MDCA_BIN", REPO / "target" / "release" / "mdca"))

SCENARIO = """version = 1
title = "packing independence of the Lamb response: {packing}, d = {d} mm"
[specimen]
packing = "{packing}"
size = "{d} mm"
extent = ["0.14 m", "0.14 m", "0.14 m"]
[material]
preset = "steel"
[rotation]
mode = "independent"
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


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    if not MDCA.is_file():
        pytest.skip(f"mdca binary not found at {MDCA}: run `cargo build --release` or set MDCA_BIN")
    return tmp_path_factory.mktemp("packing")


@lru_cache(maxsize=None)
def _run(workdir, packing, d):
    scen = workdir / f"{packing}_{d}.toml"
    scen.write_text(SCENARIO.format(packing=packing, d=d))
    out = workdir / f"{packing}_{d}.h5"
    p = subprocess.run([str(MDCA), "run", str(scen), "-o", str(out), "--quiet", "--force"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, f"mdca run failed ({p.returncode}):\n{p.stdout}\n{p.stderr}"
    with LambRun(str(out)) as run:
        res = analyse(run, -1, receivers=False)
    out.unlink()
    return res


def _difference(workdir, d):
    a, b = _run(workdir, "fcc", d), _run(workdir, "cubic", d)
    return {
        "P": a["p_axis"]["peak_radius"] - b["p_axis"]["peak_radius"],
        "S": a["s_ray"]["peak_radius"] - b["s_ray"]["peak_radius"],
        "Rayleigh x": a["surface"]["peak_x"] - b["surface"]["peak_x"],
        "Rayleigh u_z": a["surface"]["peak_value"] / b["surface"]["peak_value"] - 1,
    }


@pytest.mark.parametrize("what, factor", [("P", 1.5), ("S", 1.5), ("Rayleigh x", 1.0), ("Rayleigh u_z", 1.0)])
def test_fcc_and_cubic_converge_to_the_same_response(workdir, what, factor):
    coarse, fine = _difference(workdir, "5")[what], _difference(workdir, "2.5")[what]
    assert abs(fine) * factor < abs(coarse), (
        f"{what}: FCC − cubic is {coarse:.3e} at d = 5 mm and {fine:.3e} at 2.5 mm "
        f"(must shrink by {factor})")
