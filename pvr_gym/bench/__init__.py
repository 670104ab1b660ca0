"""The benchmark: protocol suites, running them (locally or on Ray), statistics, reports."""

from .jobs import Job, prepare_task, read_records, run_job
from .report import compare_folders, plots, report, tables
from .runner import finalize, run_suite
from .stats import ScoreTable, iqm, prob_improvement, summarize
from .suites import SUITES, Condition, Method, Suite, get_suite

__all__ = [
    "SUITES",
    "Condition",
    "Job",
    "Method",
    "ScoreTable",
    "Suite",
    "finalize",
    "get_suite",
    "iqm",
    "plots",
    "prepare_task",
    "prob_improvement",
    "read_records",
    "report",
    "compare_folders",
    "run_job",
    "run_suite",
    "summarize",
    "tables",
]
