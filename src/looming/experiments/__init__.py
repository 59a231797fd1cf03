"""The paper's section 4 experiments on exactly rendered planes (figures 7-14).

:mod:`.scenes` renders sequences with exact ground truth, :mod:`.approach`
runs an estimator over them causally and scores it, :mod:`.figures` draws the
plots (the only module here that imports matplotlib).
"""

from .approach import ApproachResult, SuiteRow, run_approach, run_suite, suite_cases
from .scenes import ApproachScene, RenderedScene, SceneFrame

__all__ = ["ApproachScene", "RenderedScene", "SceneFrame", "ApproachResult", "SuiteRow", "run_approach", "run_suite", "suite_cases"]
