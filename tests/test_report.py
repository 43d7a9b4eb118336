"""The report: Wilson intervals, the summary's CI columns, PNG and PDF figures, failure pictures."""

import csv

import numpy as np
import pytest

from bookplace.evaluation import figures
from bookplace.evaluation import tables as report
from bookshelf_env import Book, Instance, Shelf, verify
from bookshelf_env.render import VIOLATION_COLOURS, render_scene


def test_wilson_intervals_match_known_values():
    lo, hi = report.wilson_interval(10, 20)
    assert lo == pytest.approx(0.2993, abs=1e-4) and hi == pytest.approx(0.7007, abs=1e-4)
    assert report.wilson_interval(0, 20) == (0.0, pytest.approx(0.1611, abs=1e-4))
    lo, hi = report.wilson_interval(20, 20)
    assert hi == 1.0 and lo == pytest.approx(0.8389, abs=1e-4)
    lo, hi = report.wilson_interval(380, 400)
    assert lo < 0.95 < hi and hi - lo < 0.05
    with pytest.raises(ValueError, match="0 <= successes <= n"):
        report.wilson_interval(3, 2)


def test_the_papers_points_are_parsed_for_n_3_only():
    points = {(p.method, p.data_size): p for p in report.paper_points(["knn_mpcc", "mpcc_zero", "admm"])}
    assert points[("knn_mpcc", 1000)].success == pytest.approx(0.994)
    assert points[("knn_mpcc", 100)].avg_time_ms == 61.0
    assert points[("admm", 0)].avg_time_ms == 260.0
    zero = points[("mpcc_zero", 0)]
    assert zero.success == pytest.approx(0.01) and zero.upper_bound and zero.avg_time_ms is None
    assert report.paper_points(["knn_mpcc"], n_books=2) == []


def _scene() -> Instance:
    stored = (Book(20, 60), Book(30, 80), Book(25, 70))
    poses = np.array([[-70.0, 30.0, 0.0], [-30.0, 40.0, 0.0], [10.0, 35.0, 0.0]])
    return Instance(Shelf(), stored, poses, Book(30, 70))


def _records() -> list[dict]:
    """Records as evaluate.py writes them: a data-driven method at two sizes and a baseline, with a
    success and a failure (the book in hand hovering 10 px and overlapping its neighbour)."""
    inst = _scene()
    good = np.vstack([inst.stored_poses, [60.0, 35.0, 0.0]])
    bad = np.vstack([inst.stored_poses, [30.0, 45.0, 0.0]])
    out = []
    for method, sizes in (("knn_mpcc", (100, 1000)), ("constructive", (0,))):
        for size in sizes:
            for seed, placement in enumerate((good, bad, good)):
                verdict = verify(inst, placement)
                out.append(
                    {
                        "method": method, "data_size": size, "seed": seed, "instance": inst.to_dict(),
                        "placement": placement.tolist(), "verified_success": verdict.success,
                        "solver_success": True, "solve_time_s": 0.01 * (seed + 1),
                        "objective": verdict.objective, "cost": verdict.cost, "trials": 1,
                        "solver": "test", "violations": [str(v) for v in verdict.violations],
                    }
                )  # fmt: skip
    return out


def test_the_summary_has_a_wilson_ci_beside_every_success_rate(tmp_path):
    records = _records()
    assert [r["verified_success"] for r in records[:3]] == [True, False, True]
    rows = report.summarise(records)
    table = report.write_summary(rows, tmp_path, "# header\n\n")
    lo, hi = report.wilson_interval(2, 3)
    assert rows[0]["verified_ci95"] == f"[{lo:.1%}, {hi:.1%}]"
    assert rows[0]["solver_ci95"] == f"[{report.wilson_interval(3, 3)[0]:.1%}, 100.0%]"
    assert "verified success [95% CI]" in table and "avg / max time [ms]" in table
    with open(tmp_path / "summary.csv") as f:
        got = list(csv.DictReader(f))
    assert {"verified_ci95", "solver_ci95", "any_candidate_ci95", "avg_time_ms"} <= set(got[0])
    assert [(r["method"], r["data_size"]) for r in got] == [("constructive", "0"), ("knn_mpcc", "100"),
                                                            ("knn_mpcc", "1000")]  # fmt: skip
    assert got[2]["paper_success"] == "99.40%"  # the paper's row at its data size
    assert (tmp_path / "summary.md").read_text().startswith("# header")


def test_the_gap_is_to_the_lowest_verified_objective_of_any_method_or_the_reference():
    records = _records()
    best = report.best_known(records)
    objective = records[0]["objective"]  # every verified record here places the same shelf
    assert best == {(3, 0): objective, (3, 2): objective}  # seed 1 never verifies: no best known
    rows = report.summarise(records)
    assert {r["avg_gap"] for r in rows} == {"0.00%"}
    better = {0: 1.01 * objective, 2: 1.01 * objective}  # f* < 0: 1 % lower
    rows = report.summarise(records, reference=better)
    gap = report.objective_gap(objective, 1.01 * objective)
    assert gap == pytest.approx(0.01 / 1.01) and rows[0]["avg_gap"] == f"{gap:.2%}"
    assert report.objective_gap(-90.0, -100.0) == pytest.approx(0.1)


def test_the_report_writes_every_figure_as_png_and_pdf_with_failures_drawn(tmp_path):
    paths = figures.write_plots(_records(), tmp_path, pictures=1)
    stems = {"success_vs_data", "solve_times", "shelves_knn_mpcc", "shelves_constructive",
             "failures_knn_mpcc", "failures_constructive"}  # fmt: skip
    assert {p.name for p in paths} == {f"{s}.{ext}" for s in stems for ext in ("png", "pdf")}
    for p in paths:
        head = p.read_bytes()[:8]
        assert head.startswith(b"%PDF") if p.suffix == ".pdf" else head == b"\x89PNG\r\n\x1a\n", p


def test_a_failure_picture_marks_each_violation_in_its_colour():
    inst = _scene()
    hover = np.vstack([inst.stored_poses, [60.0, 50.0, 0.0]])  # 15 px above the floor
    overlap = np.vstack([inst.stored_poses, [30.0, 35.0, 0.0]])  # into book 2
    outside = np.vstack([inst.stored_poses, [85.0, 35.0, 0.0]])  # through the right wall
    upside = np.vstack([inst.stored_poses, [60.0, 35.0, np.pi]])  # a full half turn
    for placement, kind in ((hover, "not_on_floor"), (overlap, "overlap"), (outside, "outside_shelf"),
                            (upside, "upside_down")):  # fmt: skip
        verdict = verify(inst, placement)
        assert kind in verdict.kinds()
        image = render_scene(inst, placement, verdict)
        assert np.all(image == VIOLATION_COLOURS[kind], axis=-1).sum() > 20, kind
        clean = render_scene(inst, placement)
        assert np.all(clean == VIOLATION_COLOURS[kind], axis=-1).sum() == 0, kind
