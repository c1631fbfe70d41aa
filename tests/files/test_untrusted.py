"""The untrusted-file reader reads regular files inside their root and within their cap only,
and refuses links out of the root, devices, FIFOs and oversized files with one message."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import pytest

from twin.files import UntrustedFileError, inside, read_bytes, read_text


def test_a_regular_file_is_read_whole(tmp_path: Path) -> None:
    """A file within its cap comes back byte for byte; exactly at the cap is allowed."""
    (tmp_path / "a.csv").write_bytes(b"t_s,x\n0,1\n")
    assert read_bytes(tmp_path / "a.csv", 10) == b"t_s,x\n0,1\n"
    assert read_text(tmp_path / "a.csv", 100, root=tmp_path) == "t_s,x\n0,1\n"


def test_one_byte_over_the_cap_is_refused(tmp_path: Path) -> None:
    """Eleven bytes under a 10-byte cap: refused, naming the file and the cap."""
    (tmp_path / "a.csv").write_bytes(b"x" * 11)
    with pytest.raises(UntrustedFileError, match=r"a\.csv holds more than 10 bytes"):
        read_bytes(tmp_path / "a.csv", 10)


def test_a_device_is_refused_before_it_is_read(tmp_path: Path) -> None:
    """/dev/zero, named directly or through a link with a file's extension, is refused as a
    device at once (it would never end)."""
    (tmp_path / "course.csv").symlink_to("/dev/zero")
    for p in (Path("/dev/zero"), tmp_path / "course.csv"):
        with pytest.raises(UntrustedFileError, match="is a device, not a regular file"):
            read_bytes(p, 1 << 30)


def test_a_fifo_is_refused_without_waiting_for_a_writer(tmp_path: Path) -> None:
    """A FIFO nobody writes to is refused at once instead of hanging the reader."""
    fifo = tmp_path / "mandrel.stl"
    os.mkfifo(fifo)
    done: list[BaseException] = []

    def read() -> None:
        try:
            read_bytes(fifo, 100)
        except BaseException as e:  # noqa: BLE001 - the test looks at what was raised
            done.append(e)

    th = threading.Thread(target=read, daemon=True)
    th.start()
    th.join(5.0)
    assert done and isinstance(done[0], UntrustedFileError) and "is a FIFO" in str(done[0])


def test_a_link_out_of_the_root_is_refused_and_one_inside_is_followed(tmp_path: Path) -> None:
    """root/x -> outside/secret is refused naming both; root/y -> root/z is read."""
    root, outside = tmp_path / "root", tmp_path / "outside"
    root.mkdir()
    outside.mkdir()
    (outside / "secret").write_text("s")
    (root / "z").write_text("z")
    (root / "x").symlink_to(outside / "secret")
    (root / "y").symlink_to(root / "z")
    with pytest.raises(UntrustedFileError, match=r"leads to .*secret, outside .*root"):
        read_bytes(root / "x", 10, root=root)
    assert read_bytes(root / "y", 10, root=root) == b"z"
    assert not inside(root / "x", root) and inside(root / "y", root)


def test_a_loop_of_links_a_folder_and_a_nul_each_get_a_message(tmp_path: Path) -> None:
    """A link to itself, a folder and a name with a NUL: one UntrustedFileError each; a missing
    file stays FileNotFoundError."""
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    with pytest.raises(UntrustedFileError, match="a loop of links"):
        read_bytes(tmp_path / "loop", 10)
    with pytest.raises(UntrustedFileError, match="is a folder"):
        read_bytes(tmp_path, 10)
    with pytest.raises(UntrustedFileError, match="NUL"):
        read_bytes(str(tmp_path / "a\0b"), 10)
    with pytest.raises(FileNotFoundError):
        read_bytes(tmp_path / "missing", 10)


def test_text_that_is_not_utf8_is_refused_at_its_line_and_column(tmp_path: Path) -> None:
    """A Latin-1 byte on line 2, column 3: named so; a UTF-8 byte-order mark is dropped."""
    (tmp_path / "a.csv").write_bytes(b"t_s\n0,\xe9\n")
    with pytest.raises(UntrustedFileError, match=r"line 2, column 3: not UTF-8"):
        read_text(tmp_path / "a.csv", 100)
    (tmp_path / "b.csv").write_bytes(b"\xef\xbb\xbft_s\n")
    assert read_text(tmp_path / "b.csv", 100) == "t_s\n"


def test_a_file_growing_past_the_cap_is_cut_off_while_read(tmp_path: Path) -> None:
    """The cap counts bytes read, not st_size: /proc's files report size 0 and still stop at
    the cap (here one of the kernel's many-line files, where it is regular)."""
    p = Path("/proc/self/maps")
    if not p.exists():
        pytest.skip("no /proc here")
    t0 = time.perf_counter()
    with pytest.raises(UntrustedFileError, match="holds more than 16 bytes"):
        read_bytes(p, 16)
    assert time.perf_counter() - t0 < 1.0
