"""Offline data generation and learner training: ``generate`` labelled datasets, ``fit`` learners,
``export-minari`` solver rollouts (``python train.py --help`` for the usage examples and every flag).

    python train.py generate --n 1000 --out runs/data/n3_mpcc     # MPCC labels, 2 processes, resumable
    python train.py fit --learner knn --data runs/data/n3_mpcc    # -> runs/learners/knn_n3

A thin command line over :mod:`bookplace.commands.train` (also installed as ``bookplace-train``):
datasets from :mod:`bookplace.collect`, learners from :mod:`learners`, Minari export from
:mod:`learners.minari_export`.
"""

import sys

from bookplace.commands.train import main

if __name__ == "__main__":
    sys.exit(main())
