"""Experiments that both simulate and identify: studies, comparisons, evaluation campaigns.

``compare`` (the seed's Table 3 on one dataset), ``run_study`` (a resumable grid of seeded runs,
returning a ``StudyOutcome``), ``build_study`` (a ``Study`` from a grid), ``summarise_folder`` (a
``StudySummary``), ``seed_case`` (the seed's Table-2 datasets), ``run`` (``calsim run`` as a call:
a ``RunSpec`` in, a ``RunOutcome`` out; run.py).
"""

from calsim.models.exports import lazy_exports

__getattr__, __all__ = lazy_exports(
    __name__,
    {
        "compare": "compare", "Comparison": "compare", "seed_case": "compare",
        "run": "run", "RunSpec": "run", "RunOutcome": "run",
        "run_study": "study", "build_study": "spec", "expand": "spec",
        "summarise_folder": "summary", "read_results": "results", "read_study_json": "results",
        "Study": "definition", "StudyOutcome": "records", "StudySummary": "records", "RunRow": "records",
    },
)
