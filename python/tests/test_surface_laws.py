"""mdca_tools.surface_laws: the side-by-side tables of the Lamb study under several surface
laws, on synthetic summaries (the figures must land in the right columns, the law names
must follow the moduli, and the targets must be judged by the issue's thresholds)."""

import json

from mdca_tools import surface_laws as sl

G = 7800.0 * 3190.0**2


def _run(d, corr5, amp5, dt5, speed_cR):
    rec = {"vs_exact": {"corr": corr5, "amplitude_ratio": amp5, "arrival_error": dt5 * 1e-6},
           "vs_depth": {"amplitude_ratio": amp5 / 1.065}}
    rec10 = {"vs_exact": {"corr": corr5 - 0.02, "amplitude_ratio": amp5, "arrival_error": 2 * dt5 * 1e-6}}
    return {"d": d, "receivers": {"5": rec, "10": rec10},
            "pulse_speed": {"5-10": {"error_vs_exact_measure": speed_cR / 100 + 0.002,
                                     "error_vs_cR": speed_cR / 100}}}


def _study(tmp_path, name, law, runs):
    folder = tmp_path / name
    folder.mkdir()
    summary = {"results": {"point": runs}, "orders": {"point": {"corr@5cm": {"p": 2.0}}}, "law": law,
               "runs": {}, "material": {"vp": 5950.0, "vs": 3190.0, "rho": 7800.0, "T": 5e-6}}
    (folder / "convergence.json").write_text(json.dumps(summary))
    return str(folder)


def test_tables_and_targets(tmp_path):
    paper = _study(tmp_path, "paper", {"surface": "paper", "c_t": G, "c_b": G},
                   [_run(2.5e-3, 0.6, 0.64, -1.8, 6.0), _run(1.25e-3, 0.86, 0.88, -1.0, 2.6)])
    good = _study(tmp_path, "good", {"surface": "completed", "c_t": 0.1406 * G, "c_b": 0.1 * G},
                  [_run(1.25e-3, 0.99, 1.04, -0.1, -0.06)])
    text = sl.report([paper, good])
    assert "| paper, disc | 1.25 | 0.860 | 0.840 | 0.880 | 0.826 |" in text
    assert "| paper, disc | order p | 2.00 |" in text
    rows = [l for l in text.splitlines() if l.startswith("| completed, bar c_t, c_b = 0.100 G |")]
    assert rows, text
    target_row = rows[-1]
    # corr 0.99 / 0.97, amp 1.04, amp at depth 0.977, Δt -0.1 / -0.2 µs, c -0.06 %: all met
    assert target_row.count("yes") == 7 and "no" not in target_row.split("|", 2)[2]
    paper_target = [l for l in text.splitlines() if l.startswith("| paper, disc | 0.86")][0]
    assert paper_target.count("no") == 7
