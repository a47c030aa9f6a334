"""Command-line entry points: ``thz-uav-train``, ``thz-uav-evaluate``, ``thz-uav-reproduce`` (also ``python -m
agents.cli.train`` and so on, and the top-level ``train.py``, ``evaluate.py``, ``reproduce.py`` of a checkout)."""
