"""The page's recordings: each method's run written as a cell log while it runs, and the logs
zipped for the Results folder's download when the run finishes (design.md §17).

The session's thread owns one ``RunLogs``: at each course of a recorded run it hands every loop
a ``Recorder`` writing into a folder of its own in the temp folder; the finished run's logs come
back as one zip (``<method>.mcap``, a ply's later courses ``<method>_course<N>.mcap``), and the
folder goes. A run reset or replaced before its end leaves nothing behind.
"""

from __future__ import annotations

import io
import shutil
import tempfile
import zipfile
from pathlib import Path

from twin.run.build import Prepared
from twin.run.experiment import MethodRun
from twin.run.loop import ClosedLoop
from twin.run.recording import Recorder

__all__ = ["RunLogs", "LOGS_ZIP"]

LOGS_ZIP = "cell_logs.zip"
"""The download's name."""


class RunLogs:
    """The cell logs of the run in progress (simulation thread only)."""

    def __init__(self) -> None:
        self._dir: Path | None = None
        self._recorders: dict[str, Recorder] = {}
        self._written: list[Path] = []

    @property
    def recording(self) -> bool:
        """A run is being recorded."""
        return self._dir is not None

    def start_course(self, prep: Prepared, loops: dict[str, ClosedLoop], course: int) -> None:
        """Record every loop of a course (course: from 1)."""
        if self._dir is None:
            self._dir = Path(tempfile.mkdtemp(prefix="afp_page_logs_"))
        tail = f"_course{course}" if course > 1 else ""
        self._recorders = {
            m: Recorder(self._dir / f"{m}{tail}.mcap", prep, m, loop) for m, loop in loops.items()
        }

    def finish_course(self, results: dict[str, MethodRun]) -> None:
        """The course ran to its end: its logs get their errors and close."""
        for m, rec in self._recorders.items():
            rec.finish(results[m].record)
            self._written.append(rec.writer_path)
        self._recorders = {}

    def zipped(self) -> bytes:
        """Every finished log in one zip (then the folder goes)."""
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:  # MCAP's chunks are compressed
            for p in self._written:
                z.write(p, p.name)
        self.discard()
        return buf.getvalue()

    def discard(self) -> None:
        """Leave nothing of the recording behind (a run reset or replaced)."""
        for rec in self._recorders.values():
            rec.writer.close()
        self._recorders = {}
        self._written = []
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)
            self._dir = None
