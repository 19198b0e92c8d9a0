"""The measured figures of the Python tests, written for docs/validation.md: the same records
as the Rust tests' (tests/common/record.rs), one JSON file `<dir>/<key>.json`, where `dir` is
MDCA_VALIDATION_DIR or <repo>/target/validation. `python3 -m mdca_tools.validation rust-table`
turns them into the table "Figures of the tests". Call `record` after the assertion it reports
has passed, so the table never shows a figure that failed its test."""

import json
import os
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _dir():
    return Path(os.environ.get("MDCA_VALIDATION_DIR", REPO / "target" / "validation"))


def _test_name():
    # "python/tests/test_x.py::test_y (call)" while a test runs
    current = os.environ.get("PYTEST_CURRENT_TEST", "")
    # without the parameters' id ("[case-1.0-1.414...]"): the key names the case
    return current.split(" ")[0].split("[")[0] if current else "python/tests"


def record(key, claim, measured, reference, reference_from, unit, tolerance, note=""):
    """One claim: measured against reference (relative tolerance; absolute when the reference
    is 0), from a reference derived outside mdca (reference_from names it)."""
    measured, reference, tolerance = float(measured), float(reference), float(tolerance)
    assert all(ch.isalnum() or ch in "._-" for ch in key), f"record key {key!r}: use [A-Za-z0-9._-]"
    within = abs(measured) <= tolerance if reference == 0 else abs(measured / reference - 1) <= tolerance
    assert within, f"{key}: {measured} against {reference} outside {tolerance}: assert before recording"
    test = _test_name()
    if not test.startswith("python/"):
        test = "python/tests/" + test.split("/")[-1]
    rec = {"key": key, "claim": claim, "measured": measured, "reference": reference,
           "reference_from": reference_from, "unit": unit, "tolerance": tolerance, "note": note,
           "test": test}
    d = _dir()
    d.mkdir(parents=True, exist_ok=True)
    tmp = d / f".{key}.json.tmp"
    tmp.write_text(json.dumps(rec, indent=2, ensure_ascii=False) + "\n")
    tmp.replace(d / f"{key}.json")
