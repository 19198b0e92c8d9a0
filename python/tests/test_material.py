"""mdca_tools.material: the constants of a [material] table, derived in Python from the
scenario text (independent of mdca), and its cross-check against /parameters/derived."""

import math

import h5py
import numpy as np
import pytest

from mdca_tools import material


def test_paper_steel():
    c = material.constants({"preset": "steel"})
    assert c["rho"] == 7800.0 and c["vp"] == pytest.approx(5950.0, rel=1e-15)
    assert c["G"] == pytest.approx(7800 * 3190**2, rel=1e-15)
    assert c["lam"] == pytest.approx(7800 * (5950**2 - 2 * 3190**2), rel=1e-14)
    assert c["E"] == pytest.approx(206.10e9, rel=1e-4) and c["nu"] == pytest.approx(0.2983, abs=1e-4)


def test_units_pairs_and_overrides():
    a = material.constants({"density": "7.8 g/cm^3", "vp": "5.95 km/s", "vs": "3190 m/s"})
    b = material.constants({"preset": "steel"})
    for k in b:
        assert a[k] == pytest.approx(b[k], rel=1e-14), k
    e = material.constants({"density": "2700 kg/m^3", "E": "70 GPa", "nu": 0.33})
    assert e["G"] == pytest.approx(70e9 / 2.66) and e["K"] == pytest.approx(70e9 / (3 * 0.34))
    kg = material.constants({"density": 1000, "K": "2 GPa", "G": "1 GPa"})
    assert kg["vs"] == pytest.approx(math.sqrt(1e6)) and kg["lam"] == pytest.approx(2e9 - 2e9 / 3)
    # density overrides the preset's and keeps its moduli
    light = material.constants({"preset": "steel", "density": 3900})
    assert light["G"] == b["G"] and light["vs"] == pytest.approx(b["vs"] * math.sqrt(2))
    for bad in [{"density": 1}, {"preset": "unobtainium"}, {"density": 1, "E": 1, "G": 1},
                {"density": "1 furlong", "K": 1, "G": 1}]:
        with pytest.raises(ValueError):
            material.constants(bad)


def _file(path, scenario, derived):
    with h5py.File(path, "w") as f:
        f["parameters/scenario_effective"] = scenario
        for k, v in derived.items():
            f[f"parameters/derived/{k}"] = np.float64(v)
    return h5py.File(path, "r")


def test_from_file_checks_what_mdca_derived(tmp_path):
    c = material.constants({"preset": "steel"})
    good = {"density": c["rho"], "shear_modulus": c["G"], "lambda": c["lam"], "vp": c["vp"], "vs": c["vs"]}
    text = '[material]\npreset = "steel"\n[rotation]\nmode = "none"\n'
    with _file(tmp_path / "a.h5", text, good) as f:
        assert material.from_file(f)["G"] == c["G"]
    wrong = dict(good, shear_modulus=c["G"] * (1 + 1e-9))  # a derivation bug of 1e-9
    with _file(tmp_path / "b.h5", text, wrong) as f, pytest.raises(ValueError, match="shear_modulus"):
        material.from_file(f)
