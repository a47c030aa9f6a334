"""The reproduction pipeline behind ``reproduce.py``: the grid as data (:mod:`.grid`, ``grid.yaml``), the
training jobs (:mod:`.jobs`), the evaluation studies (:mod:`.studies`) and ``RESULTS.md`` (:mod:`.report`)."""
