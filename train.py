"""Offline data generation and learner training from the command line (CleanRL-style script).

    python train.py generate --n 5000 --out runs/data/n3_mpcc            # MPCC labels, 2 processes
    python train.py generate --n 200 --label miqp --out runs/data/n3_miqp  # full-MIQP labels (slow)
    python train.py generate --n 1000 --label best --out runs/data/n3_best # best of several starts
    python train.py generate --n 5000 --out runs/data/n3_mpcc --backend ray
    python train.py generate --n 5000 --out runs/data/n3_mpcc --backend ray --ray-address auto  # ray start
    python train.py fit --learner knn --data runs/data/n3_mpcc --out runs/learners/knn_n3
    python train.py fit --learner coco --data runs/data/n3_mpcc --size 1000 --out runs/learners/coco_1000
    python train.py export-minari --data runs/data/n3_mpcc --dataset-id bookplace/n3-mpcc-v0
    python train.py export-minari --method mpcc_constructive --n 200 --dataset-id bookplace/n3-cmpcc-v0

Each subcommand has one frozen dataclass of arguments; every field is a flag (``--field-name``)
with its comment as help. A run writes its config and git commit next to its results
(``meta.json`` and ``generate_args.json`` in the output directory). Re-running the same command
resumes: finished shards are kept and only missing ones are solved.

A thin command line over :mod:`bookplace.commands.train` (also installed as ``bookplace-train``):
datasets from :mod:`bookplace.collect`, learners from :mod:`learners`, Minari export from
:mod:`learners.minari_export`.
"""

import sys

from bookplace.commands.train import main

if __name__ == "__main__":
    sys.exit(main())
