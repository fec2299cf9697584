"""The lake: a sequence's log (``logs/<seq_id>.mcap``), the tables beside the logs
(``tables/``), the splits over them (``splits/``) and the estimates written back.

Everything that knows the lake's folders and file formats is here; what is computed from
them (estimators, metrics, viewers) is in later stages.
"""
