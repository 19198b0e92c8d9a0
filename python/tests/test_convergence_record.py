"""The generated blocks of the convergence section of docs/validation.md
(mdca_tools.convergence_record): the committed record generates them, and --check fails on a
hand edit of a generated number."""

import json
from pathlib import Path

from mdca_tools import convergence_record

ROOT = Path(__file__).resolve().parents[2]
RECORD = ROOT / "validation" / "convergence.json"


def test_the_record_names_its_commit_and_every_study():
    env = json.loads(RECORD.read_text())
    assert len(env["commit"]) >= 40 and env["date"].endswith("UTC")
    assert set(env["studies"]) == {"near", "far", *(f"law:{law}" for law in convergence_record.LAWS)}
    # no path of the machine that made it
    assert "/work/" not in RECORD.read_text() and "/home/" not in RECORD.read_text()


def test_check_fails_on_a_hand_edit(tmp_path):
    env = json.loads(RECORD.read_text())
    doc = (ROOT / "docs" / "validation.md").read_text()
    assert convergence_record.transform(doc, env) == doc, "docs/validation.md is not up to date with the record"
    start = doc.index("<!-- BEGIN convergence-runs")
    row = doc.index("| point | 2.5 |", start)
    cell = doc.index("| 0.", row + 20)
    edited = doc[:cell] + "| 0.999" + doc[cell + 7:]
    path = tmp_path / "validation.md"
    path.write_text(edited)
    args = ["table", str(RECORD)]
    assert convergence_record.main(args + ["--check", str(path)]) == 1
    assert convergence_record.main(args + ["--update", str(path)]) == 0
    assert path.read_text() == doc
