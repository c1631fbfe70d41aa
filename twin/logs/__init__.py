"""Cell logs: what a cell records at its sensor rate, as MCAP or a wide CSV file (design.md §17).

The format is ``schema``; ``writer`` writes it (the twin's recordings add the frames and poses
Foxglove and Rerun show); ``reader`` and ``csv_layout`` read it into a checked ``CellLog``
(``cell_log``). Replay and identification (``twin.replay``) take a ``CellLog``.
"""

from twin.logs.cell_log import CellHeader, CellLog, CellLogError, check_log
from twin.logs.csv_layout import log_from_csv, log_to_csv
from twin.logs.reader import log_from_bytes, read_cell_log
from twin.logs.schema import LOG_SCHEMA, OBJECTS, SCHEMAS, TOPICS
from twin.logs.writer import CellLogWriter

__all__ = [
    "CellHeader",
    "CellLog",
    "CellLogError",
    "CellLogWriter",
    "LOG_SCHEMA",
    "OBJECTS",
    "SCHEMAS",
    "TOPICS",
    "check_log",
    "log_from_bytes",
    "log_from_csv",
    "log_to_csv",
    "read_cell_log",
]
