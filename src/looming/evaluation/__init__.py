"""Evaluation: the paper's experiments, the suite, the bench of every method, reports and figures.

* :mod:`.approach`: one method over a rendered approach, scored causally;
* :mod:`.suite`: textures x the paper's cases x methods;
* :mod:`.bench`: every method on the same frames under every condition of
  :mod:`looming.synthetic.conditions`;
* :mod:`.metrics`: the scores (relative error, motion-in-depth error, summaries);
* :mod:`.reports`: tables and formatting; :mod:`.figures`: the plots
  (matplotlib imported there only, when a figure is drawn).
"""

from .approach import ApproachResult, run_approach
from .suite import SuiteRow, run_suite, suite_cases

__all__ = ["ApproachResult", "run_approach", "SuiteRow", "run_suite", "suite_cases"]
