import os

# Headless plotting everywhere in tests.
os.environ.setdefault("MPLBACKEND", "Agg")
