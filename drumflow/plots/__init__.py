"""drumflow.plots: the paper's figures, the K table, summary.json and report.html.

:func:`report` takes (Fields, ClosureResult) pairs, one per rotation speed, and
writes everything into a folder; figures use matplotlib's Agg canvas (no pyplot).
"""

from .report import report, summary_dict

__all__ = ["report", "summary_dict"]
