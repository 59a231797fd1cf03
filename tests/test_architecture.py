"""The layering of docs/architecture.md, enforced: which layer may import which, and where heavy libraries (ray included) load."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "looming"

#: layer -> the looming layers it may import (itself always)
ALLOWED = {
    "core": set(),
    "paper": {"core"},
    "robust": {"core"},
    "baselines": {"core"},
    "synthetic": {"core"},
    "video": {"core"},
    "evaluation": {"core", "synthetic", "video", "robust"},  # robust: relative_scale, its two-frame measurement
    "sim": {"core", "paper", "synthetic"},
    "cli": {"core", "paper", "robust", "baselines", "synthetic", "video", "evaluation", "sim"},
    # the package's own __init__ (public API) and __main__
    "__init__": {"core", "paper", "robust", "video"},
    "__main__": {"_entry"},
    "_entry": {"core", "cli"},  # the console script: signals first, then the command line
}

#: heavy or optional third-party packages -> the modules (relative to looming/) that may import them
HEAVY = {
    "matplotlib": {"evaluation/figures.py", "video/plots.py", "sim/plots.py"},
    "typer": {"cli/"},
    "rich": {"cli/"},
    "click": {"cli/"},
    "mujoco": {"sim/backend.py"},
    "gymnasium": {"sim/env.py", "sim/__init__.py"},
    "ray": {"core/parallel.py"},
    "rosbags": {"video/robotics.py"},
    "mcap": {"video/robotics.py"},
}


def _modules():
    return sorted(p for p in SRC.rglob("*.py"))


def _layer(path: Path) -> str:
    rel = path.relative_to(SRC)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def _imports(path: Path) -> list[tuple[str, int]]:
    """Absolute names of every import in the file (function-level ones included), with line numbers."""
    tree = ast.parse(path.read_text(), filename=str(path))
    pkg = ["looming", *path.relative_to(SRC).parts[:-1]]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[: len(pkg) - (node.level - 1)]
                name = ".".join(base + ([node.module] if node.module else []))
                if node.module is None:  # from . import x
                    out += [(f"{name}.{a.name}", node.lineno) for a in node.names]
                    continue
            else:
                name = node.module or ""
            out.append((name, node.lineno))
    return out


def test_every_module_is_in_a_known_layer():
    layers = {_layer(p) for p in _modules()}
    assert layers <= set(ALLOWED), f"modules outside the documented layers: {sorted(layers - set(ALLOWED))}"


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(SRC)))
def test_layer_imports_follow_the_architecture(path):
    layer = _layer(path)
    rel = str(path.relative_to(SRC))
    bad = []
    for name, line in _imports(path):
        parts = name.split(".")
        if parts[0] == "looming" and len(parts) > 1:
            target = parts[1]
            if target != layer and target not in ALLOWED[layer]:
                bad.append(f"{rel}:{line} imports {name} ({layer} may import {sorted(ALLOWED[layer]) or 'no other layer'})")
        elif parts[0] in HEAVY:
            if not any(rel == m or (m.endswith("/") and rel.startswith(m)) for m in HEAVY[parts[0]]):
                bad.append(f"{rel}:{line} imports {parts[0]} (only {sorted(HEAVY[parts[0]])} may)")
    assert not bad, "\n".join(bad)


def test_the_library_loads_no_plotting_cli_or_simulator():
    """Every layer below the command line at once (looming.robust, looming.video and
    looming.evaluation.bench alone each import a subset of these, so load no more)."""
    code = (
        "import sys, looming, looming.core.estimator, looming.paper, looming.robust, looming.baselines.horn, "
        "looming.baselines.ecc_affine, looming.baselines.flow_divergence, looming.baselines.keypoint_scale, "
        "looming.synthetic, looming.synthetic.conditions, looming.video, looming.evaluation, looming.evaluation.bench, "
        "looming.sim, looming.sim.runs, looming.core.parallel;"
        "import looming.video.robotics;"
        "print(sorted(m for m in ('matplotlib', 'typer', 'rich', 'mujoco', 'ray', 'rosbags', 'mcap') if m in sys.modules))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "[]"
