"""The evaluation harness of issue 7: scene lists, the resumable parallel episode runner, summary
statistics, Table 8, Figure 13 and docs/results.md. Drake-free: the closed loop plugs in as an
episode function (see `loops.py` and `records.py`)."""
