"""The paper's case studies as data, and ``reproduce``, which runs them end to end."""

from stlverify.experiments.case_studies import (
    CASE_STUDIES,
    CaseStudy,
    figure_2b_runs,
    patrol_spec,
)
from stlverify.experiments.reproduce import Report, markdown_table, reproduce

__all__ = [
    "CASE_STUDIES",
    "CaseStudy",
    "patrol_spec",
    "figure_2b_runs",
    "reproduce",
    "Report",
    "markdown_table",
]
