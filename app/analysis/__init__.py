"""The analysis of a human study (SPEC section 5): pure functions over a table of submissions.

Nothing here imports the web stack or the database; ``app.services.export`` loads the table
from a live database and :func:`read_submissions_csv` from an exported CSV.
"""

from app.analysis.curves import CurvePoint, LearningCurve, learning_curves
from app.analysis.plan import AnalysisPlan, Comparison, plan_from_design, plan_from_phases
from app.analysis.records import (
    MEASURES,
    REQUIRED_COLUMNS,
    SubmissionRecord,
    SubmissionsFileError,
    parse_submissions_csv,
    read_submissions_csv,
)
from app.analysis.stats import (
    OUTLIER_SDS,
    Contrast,
    GroupSample,
    Outlier,
    PhaseSummary,
    StudyAnalysis,
    TwoSampleTest,
    analyse,
    outlier_mask,
    significance_stars,
    two_sample_test,
)
from app.analysis.summary import Summary, summarise

__all__ = [
    "MEASURES",
    "OUTLIER_SDS",
    "REQUIRED_COLUMNS",
    "AnalysisPlan",
    "Comparison",
    "Contrast",
    "CurvePoint",
    "GroupSample",
    "LearningCurve",
    "Outlier",
    "PhaseSummary",
    "StudyAnalysis",
    "SubmissionRecord",
    "SubmissionsFileError",
    "Summary",
    "TwoSampleTest",
    "analyse",
    "learning_curves",
    "outlier_mask",
    "parse_submissions_csv",
    "plan_from_design",
    "plan_from_phases",
    "read_submissions_csv",
    "significance_stars",
    "summarise",
    "two_sample_test",
]
