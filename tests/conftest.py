import os

os.environ.setdefault("MPLBACKEND", "Agg")

from hypothesis import settings  # noqa: E402

# property tests draw a fixed (derandomized) set of examples, so a run of the suite is repeatable
# and CI cannot turn red on a draw; NANOPOS_HYPOTHESIS=random explores new examples instead
settings.register_profile("repeatable", derandomize=True, database=None)
settings.register_profile("random")
settings.load_profile("random" if os.environ.get("NANOPOS_HYPOTHESIS") == "random" else "repeatable")
