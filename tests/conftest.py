import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


def brodatz_or_skip():
    from looming.synthetic.textures import brodatz_dir

    if brodatz_dir() is None:
        pytest.skip("Brodatz plates not found: ../shared/data/brodatz/ is absent (set LOOMING_BRODATZ_DIR)")
