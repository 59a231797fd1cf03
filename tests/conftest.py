import os

import pytest
from hypothesis import settings

os.environ.setdefault("MUJOCO_GL", "egl")

# Every run (CI's included) replays the same examples: derandomized, no example
# database, so a test passes or fails the same way on every machine and run.
# HYPOTHESIS_PROFILE=explore draws fresh examples when hunting for bugs.
settings.register_profile("ci", derandomize=True, database=None, deadline=None, print_blob=True)
settings.register_profile("explore", derandomize=False, database=None, deadline=None, print_blob=True, max_examples=500)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


def brodatz_or_skip():
    from looming.synthetic.textures import brodatz_dir

    if brodatz_dir() is None:
        pytest.skip("Brodatz plates not found: ../shared/data/brodatz/ is absent (set LOOMING_BRODATZ_DIR)")
