"""Evaluation of estimates against ground truth: metrics, evaluation reports, diffs between
versions and TUM export. Result types live in :mod:`riotlog.eval.results`; the report
module only renders them.
"""
