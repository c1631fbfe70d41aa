"""twin/study/engine.py's local cluster keeps its scratch files in a folder of its own, removed
when the cluster is closed."""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest

from twin.study.engine import close_client, start_client


def test_a_local_cluster_leaves_nothing_in_the_temp_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The cluster's lock and spill files go into one afp-twin-dask-* folder of TMPDIR while it
    runs, and TMPDIR is empty once it is closed (dask-scratch-space stayed after every study)."""
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.setattr(tempfile, "tempdir", None)  # read TMPDIR again
    client, _ = start_client(1, None, False)
    try:
        names = [p.name for p in tmp_path.iterdir()]
        assert len(names) == 1 and names[0].startswith("afp-twin-dask-"), names
    finally:
        close_client(client)
    assert list(tmp_path.iterdir()) == []
