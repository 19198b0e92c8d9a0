"""The paper's 2D Lamb runs (scenarios/lamb_2d_hex*.toml, full size: 11,500 automata, 40 us,
about 2 s each) checked against theory: the S pulse on the 45° ray travels at vs with an own
rotation and at √2·vs without (docs/theory.md §2.6), measured as in docs/validation.md
(mdca_tools.validation.lamb2d_s_peak: the peak of √R u_T, with the line-source pulse delay t*).

Tolerance 2 %: a bound, not derived. The 2D close packing's S-branch dispersion at the pulse
scale has no model here (its Bloch model is in tests/twod_waves_common/bloch.rs, on plane waves); the
measured deviations are −0.57 % (rotation) and −1.04 % (none), and 2 % is twice the larger.
The test still separates the paper's two cases: vs and √2·vs differ by 41 %, and each run is
also required to be more than 20 % away from the other case's speed.
"""

import math
import os
import subprocess
from pathlib import Path

import pytest

from mdca_tools import material, validation
from record import record

REPO = Path(__file__).resolve().parents[2]
MDCA = Path(os.environ.get("MDCA_BIN", REPO / "target" / "release" / "mdca"))
VS = material.constants({"preset": "steel"})["vs"]


@pytest.mark.parametrize("name, factor, other", [("lamb_2d_hex", 1.0, math.sqrt(2)),
                                                 ("lamb_2d_hex_norotation", math.sqrt(2), 1.0)])
def test_2d_lamb_shear_speed(tmp_path, name, factor, other):
    if not MDCA.is_file():
        pytest.skip(f"mdca binary not found at {MDCA}: run `cargo build --release` or set MDCA_BIN")
    out = tmp_path / f"{name}.h5"
    p = subprocess.run([str(MDCA), "run", str(REPO / "scenarios" / f"{name}.toml"), "-o", str(out), "--quiet"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, f"mdca run failed ({p.returncode}):\n{p.stdout}\n{p.stderr}"
    r = validation.lamb2d_s_peak(str(out), 40e-6)
    assert r is not None and r["time"] == pytest.approx(40e-6, rel=1e-9)
    c = factor * VS
    assert abs(r["speed"] / c - 1) < 0.02, f"{name}: S at 45° {r['speed']:.1f} m/s, theory {c:.1f} m/s"
    assert abs(r["speed"] / (other * VS) - 1) > 0.2, f"{name}: S at 45° {r['speed']:.1f} m/s"
    record(f"lamb-2d.{name}", f"2D Lamb ({name}): S speed at 45°, line-source pulse delay",
           r["speed"], c, "vs with rotation, √2·vs without (long-wave limit)", "m/s", 0.02,
           "a bound, not derived: no dispersion model of the 2D close packing at this pulse")
