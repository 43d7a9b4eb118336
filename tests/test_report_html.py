"""report.html: one self-contained page, opened in headless Chromium (Debian's ``chromium``): the
screenshot is the page drawn, the DOM holds the summary's rows, sorted on request; and the figures
it embeds read as they should (a method's style fixed by the registry, only the data sizes run,
time boxes over verified successes)."""

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from bookplace.evaluation import figures
from bookplace.evaluation.report import NO_PLACEMENT, violation_kinds, write_report
from bookplace.evaluation.tables import summarise, write_summary
from bookplace.policies.registry import available_policies
from bookshelf_env import Book, Instance, Shelf, verify

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--hide-scrollbars")  # fmt: skip


def _scene() -> Instance:
    stored = (Book(20, 60), Book(30, 80), Book(25, 70))
    poses = np.array([[-70.0, 30.0, 0.0], [-30.0, 40.0, 0.0], [10.0, 35.0, 0.0]])
    return Instance(Shelf(), stored, poses, Book(30, 70))


def _records() -> list[dict]:
    """A learned method at two data sizes and two baselines; a success, a rejected placement (the
    book in hand hovering and overlapping) and an empty answer each, times differing per method."""
    inst = _scene()
    good = np.vstack([inst.stored_poses, [60.0, 35.0, 0.0]])
    bad = np.vstack([inst.stored_poses, [30.0, 45.0, 0.0]])
    out = []
    for k, (method, size) in enumerate(
        (("knn_mpcc", 100), ("knn_mpcc", 1000), ("constructive", 0), ("mpcc_manual", 0))
    ):
        for seed, placement in enumerate((good, bad, None, good)):
            verdict = None if placement is None else verify(inst, placement)
            out.append(
                {
                    "method": method, "data_size": size, "n_books": 3, "seed": seed,
                    "theta": inst.theta.tolist(), "instance": inst.to_dict(),
                    "placement": None if placement is None else placement.tolist(),
                    "verified_success": bool(verdict and verdict.success),
                    "solver_success": placement is not None, "solver_status": "Solve_Succeeded",
                    "solve_time_s": 0.01 * (k + 1) * (seed + 1),
                    "objective": verdict.objective if verdict else None,
                    "cost": verdict.cost if verdict else None,
                    "trials": 1, "solver": "test", "identity": f"id{k}",
                    "violations": [str(v) for v in verdict.violations] if verdict else [],
                }
            )  # fmt: skip
    return out


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    records = _records()
    rows = summarise(records)
    write_summary(rows, out)
    figures.write_plots(records, out, pictures=1)
    return out, records, rows, write_report(records, rows, out, pictures=1)


def test_the_report_is_one_file_that_loads_nothing_from_elsewhere(report):
    out, records, rows, path = report
    page = path.read_text()
    assert path.name == "report.html" and path.parent == out
    refs = re.findall(r"""(?:src|href)\s*=\s*["']([^"']*)""", page)
    assert refs and all(r.startswith("data:image/png;base64,") for r in refs), {r[:40] for r in refs}
    assert "http://" not in page and "https://" not in page and "@import" not in page
    # the run's identity and machine
    for label in ("commit", "command", "test set", "verifier (env)", "CPU", "cores", "load average"):
        assert f"<dt>{label}" in page, label


def test_failures_are_grouped_by_the_violation_the_verifier_named(report):
    _, records, _, path = report
    rejected = next(r for r in records if r["placement"] is not None and not r["verified_success"])
    assert violation_kinds(rejected) == list(dict.fromkeys(v.split("[")[0] for v in rejected["violations"]))
    empty = next(r for r in records if r["placement"] is None)
    assert violation_kinds(empty) == [NO_PLACEMENT]
    page = path.read_text()
    for kind in [*violation_kinds(rejected), NO_PLACEMENT]:
        # one answer of each of the 4 (method, size) groups fails this way
        assert f"{kind}: 4 answers</h3>" in page, kind


def _chromium(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [CHROMIUM, *FLAGS, f"--user-data-dir={tmp_path / 'profile'}", *args],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip


def _num(text: str) -> float:
    match = re.search(r"[-+]?\d*\.?\d+", text)
    return float(match.group(0)) if match else float("inf")


@pytest.mark.skipif(
    CHROMIUM is None,
    reason="headless Chromium is not installed (Debian: apt-get install -y chromium; .ci/run installs it)",
)
def test_the_report_opens_in_headless_chromium_with_its_rows_sorted_and_its_images_drawn(report, tmp_path):
    out, records, rows, path = report
    url = path.resolve().as_uri()
    column = 5  # avg / max time [ms]
    dom = _chromium(tmp_path, "--dump-dom", f"{url}#sort=summary:{column}:desc")
    assert dom.returncode == 0, dom.stderr[-2000:]
    html = dom.stdout
    table = re.search(r'<table class="sortable" id="summary">(.*?)</table>', html, re.S).group(1)
    heads = re.findall(r"<th [^>]*>([^<]*)</th>", table)
    assert (
        heads[column] == "avg / max time [ms]" and 'class="desc"' in re.findall(r"<th [^>]*>", table)[column]
    )
    cells = [re.findall(r"<td>([^<]*)</td>", tr) for tr in re.findall(r"<tr>(.*?)</tr>", table, re.S)[1:]]
    assert len(cells) == len(rows) == 4
    # the browser sorted the rows by the column, slowest first: the same order Python finds
    want = sorted(rows, key=lambda r: -_num(r["avg_time_ms"]))
    assert [(c[0], c[1]) for c in cells] == [(r["method"], str(r["data_size"])) for r in want]
    # every embedded image decoded and drawn: 2 figures, 3 solved-shelf figures, 2 examples per kind
    shown = re.search(r'data-images-shown="(\d+)" data-images="(\d+)"', html)
    assert shown and shown.group(1) == shown.group(2) and int(shown.group(1)) >= 5 + 2
    shot = tmp_path / "report.png"
    res = _chromium(tmp_path, "--window-size=1280,1600", f"--screenshot={shot}", url)
    assert res.returncode == 0 and shot.exists(), res.stderr[-2000:]
    image = np.asarray(Image.open(shot).convert("RGB"))
    assert image.shape == (1600, 1280, 3)
    ink = np.any(image < 235, axis=-1).mean()  # text, table rules, the figures
    colours = len(np.unique(image.reshape(-1, 3)[::7], axis=0))
    assert ink > 0.05 and colours > 200, (ink, colours)


def test_a_method_keeps_its_style_whatever_else_is_in_the_run():
    names = available_policies()
    styles = [figures.method_style(m) for m in names]
    assert len({(s["color"], s["marker"]) for s in styles}) == len(names)  # no two registered alike
    assert figures.method_style("knn_mpcc") == styles[names.index("knn_mpcc")]  # the registry's place
    assert figures.method_style("a_plugin") == figures.method_style("a_plugin")
    assert all(s["marker"] not in ("*", "v") for s in styles)  # those are the paper's marks


def test_the_success_panel_spans_only_the_sizes_run_and_lists_the_papers_points_left_out():
    records = [r for r in _records() if r["data_size"] != 1000]
    learned, fixed, sizes, paper, omitted = figures.success_layout(records)
    assert learned == ["knn_mpcc"] and fixed == ["constructive", "mpcc_manual"] and sizes == [100]
    assert {(p.method, p.data_size) for p in paper} == {("knn_mpcc", 100), ("mpcc_manual", 0)}
    assert {(p.method, p.data_size) for p in omitted} == {("knn_mpcc", 500), ("knn_mpcc", 1000)}


def test_time_boxes_hold_verified_successes_only_and_failures_apart():
    records = _records()
    for g in figures.time_groups(records):
        mine = [r for r in records if (r["method"], r["data_size"]) == (g["method"], g["data_size"])]
        ok = [r["solve_time_s"] * 1e3 for r in mine if r["verified_success"]]
        assert g["ok_ms"] == pytest.approx(ok) and len(g["failed_ms"]) == len(mine) - len(ok) == 2
    paper = {g["method"]: g["paper_ms"] for g in figures.time_groups(records) if g["data_size"] in (0, 100)}
    assert paper["knn_mpcc"] == 61.0 and paper["constructive"] is None


def test_bars_of_methods_that_share_a_colour_differ_in_hatch():
    names = available_policies()
    looks = {(figures.method_style(m)["color"], figures.method_hatch(m)) for m in names}
    assert len(looks) == len(names)
