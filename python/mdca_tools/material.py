"""The elastic constants of a scenario's [material] table, derived here from the scenario text
(docs/scenario.md, "[material]") instead of being read from the file's /parameters/derived.

The validation's references (the exact Lamb solution, the moduli of the loading diagrams) are
computed from these, so they do not rest on mdca's own derivation. `from_file` also compares
them with what mdca derived and raises on a difference: a check of mdca that can fail.
"""

import math
import re
import tomllib

def _moduli(rho, pair):
    """(K, G) of an elastic pair at density rho."""
    keys = frozenset(pair)
    if keys == {"vp", "vs"}:
        G = rho * pair["vs"] ** 2
        return rho * pair["vp"] ** 2 - 4.0 / 3.0 * G, G
    if keys == {"E", "nu"}:
        E, nu = pair["E"], pair["nu"]
        return E / (3 * (1 - 2 * nu)), E / (2 * (1 + nu))
    if keys == {"K", "G"}:
        return pair["K"], pair["G"]
    raise ValueError(f"unknown elastic pair {sorted(keys)}")


# Presets of docs/scenario.md: density and the moduli (K, G) of the pair that defines them; a
# `density` given with a preset keeps these moduli.
PRESETS = {name: (rho, _moduli(rho, pair)) for name, (rho, pair) in {
    "steel": (7800.0, {"vp": 5950.0, "vs": 3190.0}),
    "aluminium": (2700.0, {"E": 70e9, "nu": 0.33}),
    "copper": (8960.0, {"E": 117e9, "nu": 0.34}),
    "titanium": (4430.0, {"E": 114e9, "nu": 0.34}),
    "pmma": (1190.0, {"E": 3.2e9, "nu": 0.35}),
}.items()}

_PREFIX = {"G": 1e9, "M": 1e6, "k": 1e3, "": 1.0, "c": 1e-2, "m": 1e-3, "u": 1e-6, "µ": 1e-6, "n": 1e-9}
_BASE = {"m": 1.0, "g": 1e-3, "s": 1.0, "Pa": 1.0, "N": 1.0}


def _unit_factor(unit):
    """SI factor of a unit such as "kg/m^3", "km/s", "GPa" (every factor after a "/" divides)."""
    factor, sign = 1.0, 1
    for part in re.split(r"(/)", unit.replace(" ", "")):
        if part == "/":
            sign = -1
            continue
        for tok in filter(None, part.split("*")):
            m = re.fullmatch(r"([A-Za-zµ]+)(?:\^(-?\d+))?", tok)
            if not m:
                raise ValueError(f"cannot read the unit {unit!r}")
            sym, power = m.group(1), int(m.group(2) or 1)
            if sym in _BASE:
                f = _BASE[sym]
            elif sym[:1] in _PREFIX and sym[1:] in _BASE:
                f = _PREFIX[sym[:1]] * _BASE[sym[1:]]
            else:
                raise ValueError(f"cannot read the unit {unit!r}")
            factor *= f ** (sign * power)
    return factor


def quantity(v):
    """A scenario quantity (a number in SI, or "5.95 km/s") in SI units."""
    if isinstance(v, (int, float)):
        return float(v)
    m = re.fullmatch(r"\s*([-+]?[0-9.]+(?:[eE][-+]?\d+)?)\s*(.*?)\s*", str(v))
    if not m:
        raise ValueError(f"cannot read the quantity {v!r}")
    return float(m.group(1)) * (_unit_factor(m.group(2)) if m.group(2) else 1.0)


def constants(material):
    """{rho, G, K, lam, E, nu, vp, vs} of a [material] table (docs/scenario.md)."""
    rho, moduli = None, None
    if "preset" in material:
        if material["preset"] not in PRESETS:
            raise ValueError(f"unknown preset {material['preset']!r}")
        rho, moduli = PRESETS[material["preset"]]
    given = {k: quantity(v) for k, v in material.items() if k != "preset"}
    rho = given.pop("density", rho)
    if rho is None or not (given or moduli) or (given and len(given) != 2):
        raise ValueError(f"[material] needs a density and one elastic pair: {material}")
    K, G = _moduli(rho, given) if given else moduli  # a full pair replaces the preset's moduli
    lam = K - 2.0 / 3.0 * G
    return {"rho": rho, "G": G, "K": K, "lam": lam, "E": 9 * K * G / (3 * K + G),
            "nu": (3 * K - 2 * G) / (2 * (3 * K + G)),
            "vp": math.sqrt((lam + 2 * G) / rho), "vs": math.sqrt(G / rho)}


def scenario_of(f):
    """The scenario text stored in an mdca output file (the effective one when present)."""
    par = f["parameters"]
    key = "scenario_effective" if "scenario_effective" in par else "scenario"
    v = par[key][()]
    return tomllib.loads(v.decode() if isinstance(v, bytes) else str(v))


# What mdca derived, by name in /parameters/derived.
_DERIVED = {"rho": "density", "G": "shear_modulus", "lam": "lambda", "vp": "vp", "vs": "vs"}


def from_file(f, rtol=1e-12):
    """`constants` of the file's scenario; raises when mdca derived other values."""
    c = constants(scenario_of(f)["material"])
    der = f["parameters/derived"]
    for k, name in _DERIVED.items():
        if name in der:
            v = float(der[name][()])
            if not abs(v - c[k]) <= rtol * abs(c[k]):
                raise ValueError(f"/parameters/derived/{name} = {v!r}, but the scenario gives {c[k]!r}")
    return c
