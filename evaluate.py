"""Benchmark sweep: methods × training sizes × a fixed seeded test set, beside the paper's Table I.

    python evaluate.py --quick --out runs/quick          # a few minutes on 2 cores
    python evaluate.py --methods knn_exact knn_mpcc --out runs/full   # 400 test instances
    python evaluate.py --methods knn_mpcc --learner-path runs/learners/knn_n3   # a trained artifact
    python evaluate.py --fidelity --jobs 2 --out runs/fidelity --readme README.md   # Table I, row by row
    python evaluate.py --help                            # every flag

A thin command line: the flags are the fields of :class:`bookplace.evaluation.EvalConfig`, the work
is :func:`bookplace.evaluation.evaluate` (records, tables, figures), the methods are the policies of
``bookplace.available_policies()``. Also installed as the command ``bookplace-evaluate``.
"""

from bookplace.commands.evaluate import main

if __name__ == "__main__":
    main()
