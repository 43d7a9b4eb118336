"""The benchmark harness's command line: run one suite, list the suites, or regenerate the current
numbers at the top of BENCHMARKS.md.

    python benchmarks/run.py --list
    python benchmarks/run.py verify --n 300                   # results to runs/bench/verify-<time>.jsonl
    python benchmarks/run.py verify --n 300 --out benchmarks/results/verify-2026-12-20.jsonl
    python benchmarks/run.py report                           # BENCHMARKS.md from benchmarks/results/
    python benchmarks/run.py report --check                   # exit 1 if BENCHMARKS.md is stale

Each suite's options are the fields of its frozen dataclass (``run.py SUITE --help``). The harness
records the machine, the load at the start and the end, the git commit, the date and the command
once per run (schema: ``benchmarks/harness.py``), writes the results atomically and prints them.
Run it with this checkout's packages importable (``pip install -e .``, or ``PYTHONPATH=.`` from the
repository root).
"""

from __future__ import annotations

import argparse
import datetime as dt
import shlex
import sys
from pathlib import Path

import harness
import report
import suites  # noqa: F401  (registers every suite)

from bookplace.commands.flags import add_dataclass_arguments, dataclass_values

DEFAULT_OUT = Path("runs/bench")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="benchmarks/run.py", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--list", action="store_true", help="list the suites and exit")
    sub = parser.add_subparsers(dest="command", metavar="SUITE")
    for s in harness.SUITES.values():
        p = sub.add_parser(
            s.name,
            help=s.summary,
            description=sys.modules[s.run.__module__].__doc__,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        add_dataclass_arguments(p, s.args)
        p.add_argument(
            "--out",
            type=Path,
            default=DEFAULT_OUT,
            help="results file (.jsonl) or folder for <suite>-<UTC time>.jsonl (default: runs/bench)",
        )
    rp = sub.add_parser("report", help=report.__doc__.splitlines()[0], description=report.__doc__)
    rp.add_argument(
        "--results", type=Path, nargs="+", default=[report.RESULTS], help="result files or folders"
    )
    rp.add_argument("--markdown", type=Path, default=report.MARKDOWN, help="the file to rewrite")
    rp.add_argument("--check", action="store_true", help="change nothing; exit 1 if the file is stale")
    return parser


def _out_path(out: Path, name: str) -> Path:
    if out.suffix == ".jsonl":
        return out
    stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    return out / f"{name}-{stamp}.jsonl"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = _parser()
    ns = parser.parse_args(argv)
    if ns.list:
        width = max(map(len, harness.SUITES))
        for s in harness.SUITES.values():
            print(f"{s.name:<{width}}  {s.summary}")
        return 0
    if ns.command is None:
        parser.error("name a suite (--list shows them) or 'report'")
    if ns.command == "report":
        return report.main(ns.results, ns.markdown, check=ns.check)
    s = harness.SUITES[ns.command]
    try:
        args = s.args(**dataclass_values(ns, s.args))
    except ValueError as e:
        parser.error(f"{s.name}: {e}")
    command = "python benchmarks/run.py " + shlex.join(argv)
    header, rows = harness.execute(s, args, command)
    path = harness.write_results(_out_path(ns.out, s.name), header, rows)
    print(f"{s.name}: {harness.describe(header)}, {header['wall_s']:.1f} s")
    print(harness.table(rows))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
