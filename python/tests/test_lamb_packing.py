"""Packing independence of the Lamb response (reduced size, in CI): the cubic and the FCC
packing with own rotation have the same long-wave limit (the isotropic elastic half-space), so
the difference of their responses is a lattice effect and must shrink when d is refined.

The reduced problem of tests/lamb_runs.py (quarter blocks of 0.14 m, the paper's load,
t = 20 us) at d = 5 mm and 2.5 mm: four runs (the cubic one at 2.5 mm is shared with
test_lamb_simulation.py) and their analysis.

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

import pytest

from lamb_runs import MDCA, reduced_lamb
from record import record


@pytest.fixture(scope="module", autouse=True)
def _binary():
    if not MDCA.is_file():
        pytest.skip(f"mdca binary not found at {MDCA}: run `cargo build --release` or set MDCA_BIN")


def _difference(d):
    a, b = reduced_lamb("independent", "fcc", d), reduced_lamb("independent", "cubic", d)
    return {
        "P": a["p_axis"]["peak_radius"] - b["p_axis"]["peak_radius"],
        "S": a["s_ray"]["peak_radius"] - b["s_ray"]["peak_radius"],
        "Rayleigh x": a["surface"]["peak_x"] - b["surface"]["peak_x"],
        "Rayleigh u_z": a["surface"]["peak_value"] / b["surface"]["peak_value"] - 1,
    }


@pytest.mark.parametrize("what, factor", [("P", 1.5), ("S", 1.5), ("Rayleigh x", 1.0), ("Rayleigh u_z", 1.0)])
def test_fcc_and_cubic_converge_to_the_same_response(what, factor):
    coarse, fine = _difference("5")[what], _difference("2.5")[what]
    assert abs(fine) * factor < abs(coarse), (
        f"{what}: FCC − cubic is {coarse:.3e} at d = 5 mm and {fine:.3e} at 2.5 mm "
        f"(must shrink by {factor})")
    record(f"lamb-packing.{what.replace(' ', '-').replace('_', '')}",
           f"reduced Lamb, FCC − cubic ({what}): the difference at d = 2.5 mm over that at 5 mm",
           abs(fine / coarse), 0.0, "the same isotropic long-wave limit (the difference must vanish)", "",
           1 / factor, "second order in kd would give 0.25")
