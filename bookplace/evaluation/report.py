"""``report.html``: one self-contained page per run, beside ``summary.md``, that opens offline.

It holds the run's identity (date, commit, command, model rows, verifier, test set, the gap's
reference, each method's record identity) and machine (CPU, cores, load, Python, platform); the
summary table, sortable by clicking a column's header (the compact one, and every column folded
below it); the figures :mod:`bookplace.evaluation.figures` wrote (embedded as base64 PNG); and the
failed answers grouped by the violation the verifier named (a count per method, then up to
``pictures`` examples per method: the scene before and the placement after, drawn by
:func:`bookshelf_env.render.render_scene`). Nothing is loaded from the network: styles, script and
images are inline.

A table can also be sorted from the address: ``report.html#sort=summary:4:desc`` sorts the table
``summary`` by its fifth column, descending (``full`` is the table of every column).
"""

from __future__ import annotations

import base64
import html
import io
import os
import platform
import re
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bookplace.evaluation.tables import COMPACT_FIELDS, SUMMARY_FIELDS, _cell, gap_header
from bookplace.policies.registry import available_policies, policy_spec

REPORT_FILE = "report.html"
FIGURE_STEMS = ("success_vs_data", "solve_times")
NO_PLACEMENT = "no placement returned"
_TEXT_COLUMNS = {
    "method",
    "solver",
    "gap reference",
    "violation",
    "identity",
}  # sorted as text; every other column by its number

_STYLE = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:1.5em auto;max-width:1400px;
padding:0 1em;color:#222;background:#fff}
h1{font-size:1.5em;margin-bottom:.2em}h2{font-size:1.2em;margin-top:1.6em;border-bottom:1px solid #ddd}
h3{font-size:1.05em;margin-bottom:.3em}
table{border-collapse:collapse;font-size:.85em;margin:.5em 0}
th,td{border:1px solid #ccc;padding:.25em .5em;text-align:right;white-space:nowrap}
td:first-child,th:first-child{text-align:left}
table.sortable th{cursor:pointer;background:#f0f0f0;user-select:none}
table.sortable th:hover{background:#e0e8f0}
th.asc::after{content:" \\25B2"}th.desc::after{content:" \\25BC"}
tbody tr:nth-child(even){background:#fafafa}
dl.meta{display:grid;grid-template-columns:max-content auto;gap:.15em 1em;font-size:.9em}
dl.meta dt{font-weight:600}dl.meta dd{margin:0;font-family:ui-monospace,monospace;word-break:break-all}
img{max-width:100%;height:auto;border:1px solid #eee}
figure{margin:.6em 0}figcaption{font-size:.8em;color:#444;max-width:1100px}
.examples{display:flex;flex-wrap:wrap;gap:1em}.examples figure{max-width:640px}
p.note{font-size:.85em;color:#444;max-width:1100px}
.scroll{overflow-x:auto;max-width:100%}
"""

_SCRIPT = """
function cellKey(td, text) {
  if (text) return td.textContent.trim().toLowerCase();
  var m = td.textContent.replace(/,/g, '').match(/[-+]?\\d*\\.?\\d+(e[-+]?\\d+)?/i);
  return m ? parseFloat(m[0]) : null;
}
function sortTable(table, col, desc) {
  var th = table.tHead.rows[0].cells[col], text = th.dataset.type === 'text';
  var body = table.tBodies[0], rows = Array.prototype.slice.call(body.rows);
  rows.sort(function (a, b) {
    var x = cellKey(a.cells[col], text), y = cellKey(b.cells[col], text);
    if (x === null && y === null) return 0;
    if (x === null) return 1;  // empty cells ("/") last, either way
    if (y === null) return -1;
    var c = x < y ? -1 : x > y ? 1 : 0;
    return desc ? -c : c;
  });
  rows.forEach(function (r) { body.appendChild(r); });
  Array.prototype.forEach.call(table.tHead.rows[0].cells, function (c) {
    c.classList.remove('asc', 'desc');
  });
  th.classList.add(desc ? 'desc' : 'asc');
}
document.querySelectorAll('table.sortable').forEach(function (table) {
  Array.prototype.forEach.call(table.tHead.rows[0].cells, function (th, col) {
    th.addEventListener('click', function () { sortTable(table, col, th.classList.contains('asc')); });
  });
});
window.addEventListener('load', function () {  // how many images the browser could draw (tests read it)
  var shown = Array.prototype.filter.call(document.images, function (i) {
    return i.complete && i.naturalWidth > 0;
  });
  document.body.dataset.imagesShown = shown.length;
  document.body.dataset.images = document.images.length;
});
var m = location.hash.match(/^#sort=([\\w-]+):(\\d+)(:desc)?$/);
if (m && document.getElementById(m[1])) sortTable(document.getElementById(m[1]), +m[2], !!m[3]);
"""


def _png(image: Any) -> str:
    """A data: URI of an RGB array or a PIL image, as PNG."""
    from PIL import Image

    if isinstance(image, np.ndarray):
        image = Image.fromarray(image)
    buf = io.BytesIO()
    image.save(buf, format="PNG", optimize=True)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


def _file_png(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode()


def _git(*args: str) -> str:
    try:
        return subprocess.run(["git", *args], capture_output=True, text=True, check=False).stdout.strip()
    except OSError:
        return ""


def machine() -> dict[str, str]:
    """Where the run ran: CPU model, cores, load averages, Python and platform."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        load = ", ".join(f"{x:.2f}" for x in os.getloadavg()) + " (1, 5, 15 min)"
    except OSError:
        load = "unknown"
    return {
        "CPU": cpu,
        "cores": str(os.cpu_count()),
        "load average at the report": load,
        "Python": sys.version.split()[0],
        "platform": platform.platform(),
    }


def identity(records: Sequence[dict], config: Any = None) -> dict[str, str]:
    """What the run was: date, commit, command, model rows, verifier, test set."""
    commit = _git("rev-parse", "--short", "HEAD") or "unknown"
    if commit != "unknown" and _git("status", "--porcelain", "--untracked-files=no"):
        commit += " (with uncommitted changes)"
    seeds = sorted({int(r["seed"]) for r in records})
    out = {
        "written": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "commit": commit,
        "command": "python " + " ".join(sys.argv),
        "test set": f"{len(seeds)} instances, seeds {seeds[0]}..{seeds[-1]}" if seeds else "none",
        "N (stored books)": ", ".join(sorted({str(r.get("n_books", "?")) for r in records})),
        "verifier (env)": ", ".join(sorted({str(r.get("env", "BookPlace-v0")) for r in records})),
        "model rows": ", ".join(sorted({str(r.get("model", "paper")) for r in records})),
    }
    if config is not None:
        out["output folder"] = str(config.out)
        out["training labels"] = config.label
    return out


def _table(table_id: str, heads: list[str], rows: list[list[str]], caption: str = "") -> str:
    kind = {h: "text" if h in _TEXT_COLUMNS else "num" for h in heads}
    th = "".join(f'<th data-type="{kind[h]}" title="click to sort">{html.escape(h)}</th>' for h in heads)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in rows)
    cap = f"<caption>{html.escape(caption)}</caption>" if caption else ""
    return (
        f'<div class="scroll"><table class="sortable" id="{table_id}">{cap}<thead><tr>{th}</tr></thead>'
        f"<tbody>{body}</tbody></table></div>"
    )


def summary_tables(rows: list[dict]) -> str:
    """The compact summary table and, folded, the table of every column; both sortable."""
    heads = [gap_header(rows) if h == "avg gap" else h for h, _ in COMPACT_FIELDS]
    compact = _table("summary", heads, [[_cell(r, cols) for _, cols in COMPACT_FIELDS] for r in rows])
    full_heads = [
        f"{h} ({c})" if h in ("95% CI", "avg time", "max time", "avg obj", "trials") else h
        for c, h in SUMMARY_FIELDS
    ]
    full = _table("full", full_heads, [[str(r[c]) for c, _ in SUMMARY_FIELDS] for r in rows])
    return f"{compact}<details><summary>every column (as summary.csv)</summary>{full}</details>"


def violation_kinds(record: dict) -> list[str]:
    """The violation kinds of a failed record, as named in its ``violations`` (``overlap[0, 3]=2.1``
    is ``overlap``); :data:`NO_PLACEMENT` when it has no placement."""
    if record.get("placement") is None:
        return [NO_PLACEMENT]
    kinds = [m.group(0) for v in record.get("violations") or [] if (m := re.match(r"[a-z_]+", v))]
    return list(dict.fromkeys(kinds)) or ["rejected, no violation named"]


def _example(record: dict) -> str:
    """A data URI of the scene before beside the placement after, its violations marked."""
    from PIL import Image

    from bookshelf_env import Instance, verify
    from bookshelf_env.render import render_scene

    inst = Instance.from_dict(record["instance"])
    before = Image.fromarray(render_scene(inst, scale=2.0, key=False))
    if record.get("placement") is None:
        return _png(before)
    placement = np.array(record["placement"])
    after = Image.fromarray(
        render_scene(inst, placement, verify(inst, placement, physics="always"), scale=2.0)
    )
    both = Image.new(
        "RGB", (before.width + after.width + 12, max(before.height, after.height)), (255, 255, 255)
    )
    both.paste(before, (0, 0))
    both.paste(after, (before.width + 12, 0))
    return _png(both)


def _caption(r: dict) -> str:
    data = f", data size {r['data_size']}" if _needs_data(r["method"]) else ""
    if r.get("placement") is None:
        what = f"no placement returned (solver status: {r.get('solver_status', '?')}); the scene before"
    else:
        claim = "the solver claimed success" if r.get("solver_success") else "the solver claimed failure"
        what = (
            f"rejected by verify, {claim}: {'; '.join(r.get('violations') or [])}. Left: before; right: after"
        )
    return f"{r['method']}{data}, seed {r['seed']}: {what}"


def _needs_data(method: str) -> bool:
    return method in available_policies() and policy_spec(method).needs_data


def failures_section(records: Sequence[dict], pictures: int = 3) -> str:
    """Failed answers grouped by the violation the verifier named: a count per method, then up to
    ``pictures`` examples per method and kind (a record with several kinds is counted under each)."""
    failed = [r for r in records if not r["verified_success"]]
    if not failed:
        return "<p>No failed answers: every answer was verified.</p>"
    groups: dict[str, dict[str, list[dict]]] = {}
    for r in failed:
        for kind in violation_kinds(r):
            groups.setdefault(kind, {}).setdefault(r["method"], []).append(r)
    from bookshelf_env.render import VIOLATION_COLOURS

    order = [*VIOLATION_COLOURS, NO_PLACEMENT]
    kinds = sorted(groups, key=lambda k: (order.index(k) if k in order else len(order), k))
    methods = list(dict.fromkeys(r["method"] for r in records))
    heads = ["violation", *methods]
    counts = [[k, *(str(len(groups[k].get(m, []))) for m in methods)] for k in kinds]
    parts = [
        f"<p>{len(failed)} failed answers of {len(records)}. Counts per method (an answer with several "
        "violations is counted under each):</p>",
        _table("failures", heads, counts),
    ]
    cache: dict[int, str] = {}
    for kind in kinds:
        total = sum(len(v) for v in groups[kind].values())
        colour = VIOLATION_COLOURS.get(kind)
        swatch = (
            f'<span style="display:inline-block;width:.9em;height:.9em;border:3px solid rgb{colour}"></span> '
            if colour
            else ""
        )
        parts.append(f"<h3>{swatch}{html.escape(kind)}: {total} answers</h3>")
        if pictures < 1:
            continue
        figs = []
        for recs in groups[kind].values():
            for r in recs[:pictures]:
                if id(r) not in cache:
                    cache[id(r)] = _example(r)
                figs.append(
                    f'<figure><img src="{cache[id(r)]}" alt="{html.escape(kind)}">'
                    f"<figcaption>{html.escape(_caption(r))}</figcaption></figure>"
                )
        parts.append('<div class="examples">' + "".join(figs) + "</div>")
    return "".join(parts)


def _dl(items: dict[str, str]) -> str:
    return '<dl class="meta">' + "".join(
        f"<dt>{html.escape(k)}</dt><dd>{html.escape(v)}</dd>" for k, v in items.items()
    ) + "</dl>"  # fmt: skip


def write_report(
    records: Sequence[dict], rows: list[dict], out: Path, config: Any = None, pictures: int = 3
) -> Path:
    """Write ``report.html`` into ``out`` from the run's records, its summary rows
    (:func:`bookplace.evaluation.tables.summarise`) and the figures already in ``out``; returns its path."""
    out = Path(out)
    idents = {r["method"]: str(r.get("identity", "")) for r in records}
    methods = [
        [m, policy_spec(m).solver if m in available_policies() else "", idents[m]]
        for m in dict.fromkeys(r["method"] for r in records)
    ]
    figures = []
    for stem in FIGURE_STEMS:
        if (out / f"{stem}.png").exists():
            figures.append(f'<figure><img src="{_file_png(out / f"{stem}.png")}" alt="{stem}"></figure>')
    solved = [
        f'<figure><img src="{_file_png(p)}" alt="{p.stem}"></figure>'
        for m, _, _ in methods
        if (p := out / f"shelves_{m}.png").exists()
    ]
    run = identity(records, config)
    title = f"Evaluation report: {len(methods)} methods, {run['test set'].split(',')[0]}"
    run["methods"] = ", ".join(m for m, _, _ in methods)
    body = [
        f"<h1>{html.escape(title)}</h1>",
        "<h2>Run</h2>",
        _dl(run),
        "<h2>Machine</h2>",
        _dl(machine()),
        "<h2>Summary</h2>",
        '<p class="note">Success is judged by the verifier (<code>bookshelf_env.verify</code>) with its '
        "Wilson 95 % interval; times (ms, wall clock), objective (px²), gap and trials are over verified "
        "successes; the paper's columns are its solver's claim (Table I, N = 3). Click a column's header "
        "to sort.</p>",
        summary_tables(rows),
        "<h2>Figures</h2>",
        *(figures or ["<p>No figures in this folder.</p>"]),
        "<h2>Solved shelves, before and after</h2>",
        *(solved or ["<p>None drawn (<code>--pictures 0</code>, or no verified answer).</p>"]),
        "<h2>Failures, grouped by violation</h2>",
        failures_section(records, pictures),
        "<h2>Methods and their record identities</h2>",
        _table("methods", ["method", "solver", "identity"], methods),
    ]
    page = (
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head><body>"
        + "".join(body)
        + f"<script>{_SCRIPT}</script></body></html>\n"
    )
    path = out / REPORT_FILE
    tmp = out / f".{REPORT_FILE}.tmp"
    tmp.write_text(page, encoding="utf-8")
    os.replace(tmp, path)
    return path
