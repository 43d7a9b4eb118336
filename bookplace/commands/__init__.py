"""The command lines of ``evaluate.py`` and ``train.py`` (also installed as ``bookplace-evaluate`` and
``bookplace-train``): arguments as frozen dataclasses, bad input as one line and exit 2."""
