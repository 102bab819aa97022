"""The file names of a study folder (docs/studies.md); light, so the command line's help can show them."""

STUDY_FILE = "study.json"  # the definition, definition.Study.to_json()
RESULTS = "results.csv"  # one checksummed row per finished run, results.py
LOCK = ".lock"  # the one writer's lock
SUMMARY_MD = "summary.md"
SUMMARY_JSON = "summary.json"  # records.StudySummary.to_json()
SUMMARY_RRD = "summary.rrd"
