"""The benchmark harness, run for real at a tiny budget as a user runs it (``python benchmarks/run.py``,
in a subprocess: no test imports a suite, except the N sweep's pure growth fit). Speed figures are
printed by the harness, never asserted here."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
RUN = ROOT / "benchmarks" / "run.py"


def _run(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run(
        [sys.executable, str(RUN), *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600
    )


def _records(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def test_the_harness_lists_its_suites():
    out = _run("--list")
    assert out.returncode == 0, out.stderr
    names = {line.split()[0] for line in out.stdout.splitlines()}
    assert {
        "verify",
        "generator",
        "env",
        "exact",
        "pinned_qp",
        "mpcc",
        "route",
        "labels",
        "coco_step",
    } <= names


@pytest.fixture(scope="module")
def verify_run(tmp_path_factory) -> tuple[Path, str]:
    """One run of the verify suite on 5 placements: its results file and what it printed."""
    path = tmp_path_factory.mktemp("results") / "verify.jsonl"
    out = _run("verify", "--n", "5", "--warmup", "0", "--out", str(path))
    assert out.returncode == 0, out.stderr
    return path, out.stdout


def test_a_suite_writes_one_run_header_and_rows_in_the_results_schema(verify_run):
    path, printed = verify_run
    assert "| way=new, clock=process CPU, n_books=3 | median |" in printed  # the rows, printed as a table
    header, *rows = _records(path)
    assert header["kind"] == "run" and header["schema"] == 1 and header["suite"] == "verify"
    assert header["provenance"] == "measured"
    assert header["params"] == {
        "n": 5,
        "seed": 1_000_000,
        "warmup": 0,
        "legacy": False,
        "before": False,
        "n_books": [3],
        "n_more": 300,
        "profile": False,
    }
    assert header["command"].startswith("python benchmarks/run.py verify --n 5")
    machine = header["machine"]
    assert machine["cores"] >= 1 and machine["cpu"] and machine["python"]
    assert {"numpy", "pymunk", "casadi"} <= set(machine["packages"])
    assert len(header["load"]["start"]) == 3 and len(header["load"]["end"]) == 3
    assert header["git"]["commit"] and header["started"] <= header["finished"]
    assert rows and all(r["kind"] == "row" and r["suite"] == "verify" for r in rows)
    for r in rows:
        assert set(r) == {"kind", "suite", "metric", "value", "unit", "params"}
        assert r["value"] is None or isinstance(r["value"], int | float)
        assert isinstance(r["unit"], str) and isinstance(r["params"], dict)
    by = {(r["metric"], r["params"].get("way")) for r in rows}
    assert {("median", "new"), ("median", "full"), ("p90", "new")} <= by
    agree = next(r for r in rows if r["metric"] == "agree")
    assert agree["params"]["of"] == 5 and 0 <= agree["params"]["k"] <= 5
    assert [p.name for p in path.parent.iterdir()] == [
        "verify.jsonl"
    ]  # written atomically: no temporary left


def test_the_report_rewrites_only_the_section_between_the_markers(verify_run, tmp_path):
    results = verify_run[0].parent
    page = tmp_path / "B.md"
    before, after = "# Title\n\nkept above\n", "\nkept below\n"
    page.write_text(before + "<!-- current:start -->\nold text\n<!-- current:end -->" + after)
    assert _run("report", "--results", str(results), "--markdown", str(page), "--check").returncode == 1
    out = _run("report", "--results", str(results), "--markdown", str(page))
    assert out.returncode == 0, out.stderr
    text = page.read_text()
    assert text.startswith(before + "<!-- current:start -->\n") and text.endswith(
        "<!-- current:end -->" + after
    )
    assert "old text" not in text
    line = next(x for x in text.splitlines() if "verify, default" in x)
    assert "ms CPU" in line and "[1]" in line
    assert "not measured yet" in text  # figures without a result say so; nothing is made up
    assert "1. measured: " in text and "python benchmarks/run.py verify --n 5" in text
    assert _run("report", "--results", str(results), "--markdown", str(page), "--check").returncode == 0


def test_benchmarks_md_is_generated_from_the_committed_results():
    """The current numbers in BENCHMARKS.md are what ``run.py report`` makes of benchmarks/results/,
    and every transcribed run names a section of the history that exists."""
    out = _run("report", "--check")
    assert out.returncode == 0, out.stdout + out.stderr
    headings = {
        line.lstrip("#").strip()
        for line in (ROOT / "BENCHMARKS.md").read_text().splitlines()
        if line.startswith("#")
    }
    for path in (ROOT / "benchmarks" / "results").glob("*.jsonl"):
        for rec in _records(path):
            if rec["kind"] == "run":
                assert rec["provenance"] in ("measured", "transcribed"), path
                assert rec["provenance"] == "measured" or rec["source_section"] in headings, rec[
                    "source_section"
                ]


def test_the_exact_suite_runs_at_a_tiny_budget(tmp_path):
    path = tmp_path / "exact.jsonl"
    out = _run("exact", "--n", "3", "--max-iter", "none", "30", "--out", str(path))
    assert out.returncode == 0, out.stderr
    rows = [r for r in _records(path) if r["kind"] == "row" and "max_iter" in r["params"]]
    runs = {(r["params"]["source"], r["params"]["max_iter"]) for r in rows}
    assert len(runs) == 2 * 3  # two caps, three sources
    for source, cap in runs:
        mine = {
            r["metric"]: r for r in rows if (r["params"]["source"], r["params"]["max_iter"]) == (source, cap)
        }
        n = mine["candidates"]["value"]
        assert mine["verified"]["params"]["k"] <= mine["found"]["params"]["k"] <= n


def test_bad_suite_options_are_usage_errors():
    out = _run("verify", "--n", "0")
    assert out.returncode == 2 and "n >= 1" in out.stderr


def test_query_ab_answers_every_query_on_both_sides_and_compares_them(tmp_path):
    """This checkout against itself: the same verdicts and placements, a ratio, the profile parts."""
    path = tmp_path / "ab.jsonl"
    out = _run("query_ab", "--old", str(ROOT), "--method", "constructive", "--size", "0", "--n-test", "4",
               "--out", str(path))  # fmt: skip
    assert out.returncode == 0, out.stderr
    rows = {(r["metric"], r["params"].get("code"), r["params"].get("part")): r["value"]
            for r in _records(path) if r["kind"] == "row"}  # fmt: skip
    assert rows[("verdicts_differ", None, None)] == 0
    assert rows[("placement_max_diff", None, None)] == 0.0
    assert rows[("n", "old", None)] == rows[("n", "new", None)] == 4
    assert rows[("ratio_median", None, None)] > 0
    parts = {"proposal", "solver_python", "backend", "verify", "other"}
    assert {p for (m, c, p) in rows if m == "share" and c == "new"} == parts


def test_query_ab_refuses_a_folder_that_is_no_checkout(tmp_path):
    out = _run("query_ab", "--old", str(tmp_path), "--n-test", "1")
    assert out.returncode == 2 and "--old must be a checkout" in out.stderr


def test_the_n_sweep_fits_a_power_law_and_an_exponential_exactly():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        from suites.n_sweep import growth
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    ns = [3, 4, 5, 6, 7, 8]
    power = growth(ns, [2.0 * n**1.5 for n in ns])
    assert power["power"] == pytest.approx(1.5) and power["power_r2"] == pytest.approx(1.0)
    expo = growth(ns, [0.5 * np.exp(0.4 * n) for n in ns])
    assert expo["exp"] == pytest.approx(0.4) and expo["exp_r2"] == pytest.approx(1.0)
    assert expo["power_r2"] < 1.0


def test_the_shift_suite_measures_each_method_on_each_distribution(tmp_path):
    path = tmp_path / "shift.jsonl"
    out = _run("shift", "--distributions", "paper", "tall", "--methods", "constructive", "--n-test", "3",
               "--folder", str(tmp_path / "runs"), "--out", str(path))  # fmt: skip
    assert out.returncode == 0, out.stderr
    rows = {(r["metric"], r["params"]["distribution"]): r for r in _records(path) if r["kind"] == "row"}
    for name in ("paper@v1", "tall@v1"):
        assert rows[("verified", name)]["params"]["of"] == 3
        assert 0 <= rows[("safety_net", name)]["params"]["k"] <= 3
        assert rows[("median", name)]["value"] > 0
    assert "shipped" in rows[("gap", "paper@v1")]["params"]["to"]  # the paper's test set: the reference
    assert "this run" in rows[("gap", "tall@v1")]["params"]["to"]  # a shifted one: the run's own best
    assert (tmp_path / "runs" / "shift.md").is_file()


def test_route_times_a_setting_beside_the_default_under_its_own_name(tmp_path):
    """``policy:size:key=value`` passes options to the factory; its rows name the setting, and each
    method carries the mean objective of its verified answers."""
    path = tmp_path / "route.jsonl"
    out = _run("route", "--n-test", "2", "--methods", "constructive:0", "mpcc_constructive:0",
               "mpcc_constructive:0:mpcc_strategy=ipopt", "--out", str(path))  # fmt: skip
    assert out.returncode == 2 and "number or true/false" in out.stderr  # a string option is refused
    out = _run("route", "--n-test", "2", "--methods", "constructive:0", "knn_exact:x", "--out", str(path))
    assert out.returncode == 2 and "policy:size" in out.stderr
    data = tmp_path / "data"
    made = subprocess.run(
        [sys.executable, str(ROOT / "train.py"), "generate", "--n", "6", "--shard-size", "6", "--jobs", "1",
         "--no-progress", "--out", str(data / "n3_mpcc")],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert made.returncode == 0, made.stderr
    out = _run("route", "--n-test", "2", "--methods", "constructive:0", "knn_exact:4",
               "knn_exact:4:rank_first=1,k=2", "--data-dir", str(data), "--out", str(path))  # fmt: skip
    assert out.returncode == 0, out.stderr
    rows = {(r["metric"], r["params"]["method"]): r for r in _records(path) if r["kind"] == "row"}
    assert rows[("verified", "knn_exact[rank_first=1,k=2]")]["params"]["of"] == 2
    assert rows[("verified", "knn_exact")]["params"]["data"] == 4
    assert rows[("objective_mean", "knn_exact")]["value"] < 0  # f = cost − Σ‖c‖², negative on N = 3
    assert rows[("objective_mean", "constructive")]["params"]["over"] == "verified queries"


def test_the_labels_suite_splits_ipopts_share_of_a_best_label(tmp_path):
    """--ipopt-share: IPOPT's own clock counted over every MPCC start of the rows, a share of the
    rows' wall time, and the ceiling it sets (1 / share)."""
    path = tmp_path / "labels.jsonl"
    out = _run("labels", "--ipopt-share", "2", "--out", str(path))
    assert out.returncode == 0, out.stderr
    rows = {r["metric"]: r for r in _records(path)[1:]}
    ipopt, evaluations = rows["ipopt_wall_share"]["value"], rows["nlp_evaluation_share"]["value"]
    assert rows["ipopt_wall_share"]["params"]["mpcc_solves"] >= 2  # two starts are MPCCs per row
    assert 0 < evaluations < ipopt < 100
    assert rows["speedup_ceiling"]["value"] == pytest.approx(100 / ipopt)
