"""Build the package's best-known reference (:mod:`bookplace.evaluation.reference`) from
``evaluate.py --out`` folders of the standard test set:

    python -m bookplace.commands.best_known runs/ref400 --n-books 3 --note "what data the learners used"

Every verified record of N in the folders counts; each instance keeps its cheapest one.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from bookplace.evaluation.reference import read_reference, shipped_path, write_reference


def main(argv: list[str] | None = None) -> None:
    """Build the reference of N from evaluate.py --out folders (every record of N counts)."""
    from bookplace.evaluation.records import load_done

    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("folders", nargs="+", type=Path, help="evaluate.py --out folders")
    parser.add_argument("--n-books", type=int, default=3)
    parser.add_argument("--out", type=Path, default=None, help="default: the package's file of N")
    parser.add_argument("--note", default="", help="a line of provenance (the data the learners used)")
    args = parser.parse_args(argv)
    records = [
        r
        for folder in args.folders
        for r in load_done(folder / "results.jsonl").values()
        if int(r["n_books"]) == args.n_books
    ]
    path = write_reference(records, args.n_books, args.out or shipped_path(args.n_books), args.note)
    ref = read_reference(path)
    print(f"wrote {path}: {len(ref.objectives)} instances, {ref.provenance['wins']}")


if __name__ == "__main__":
    main()
