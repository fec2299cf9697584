"""riotlog: OxIOD to MCAP logs and Parquet tables, SQL splits, RIOT-family models, replay, diffs."""

from riotlog.errors import RiotlogError

__version__ = "0.1.0"
__all__ = ["RiotlogError", "__version__"]
