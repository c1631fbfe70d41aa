"""Reading a file the twin did not write: regular files only, inside a root, bounded while read.

Every file that comes from outside (a trajectory, a mandrel, a gains, scenario, study or tuning
file, a results folder's files, a cell log) is untrusted: it may be a link to a file elsewhere,
a device that never ends (``/dev/zero``), a FIFO that never answers, or far larger than its kind
needs. :func:`read_bytes` opens it so that none of these costs anything:

- the path is resolved (links followed) and, when a ``root`` is given, must lie inside it, so a
  link inside a results folder cannot reach a file outside the folder's root;
- the file is opened without blocking and must be a regular file (a FIFO, device or socket is
  refused before a byte is read); on Linux the opened descriptor's own path is checked against
  the root again, so a link swapped in between the check and the open gains nothing;
- bytes are counted as they are read, never trusted from ``st_size`` (which a device reports as
  0 and a growing file understates): one byte past ``cap_bytes`` and the read stops.

Each refusal is an :class:`UntrustedFileError` (a ``ValueError``) naming the file, what is wrong
and what to do; a missing file stays a ``FileNotFoundError`` so callers can say which file is
missing in their own words.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

__all__ = ["UntrustedFileError", "NotTextError", "read_bytes", "read_text", "inside"]

_CHUNK = 1 << 16


class UntrustedFileError(ValueError):
    """A file refused before (or while) it was read: not regular, out of its root, too large,
    or not text."""


class NotTextError(UntrustedFileError):
    """A file that should be UTF-8 text and is not."""


def _mib(n: int) -> str:
    return f"{n / (1 << 20):.3g} MiB" if n >= 1 << 20 else f"{n:,} bytes"


def inside(path: Path, root: Path) -> bool:
    """Whether ``path``, with every link followed, lies inside ``root`` (also resolved)."""
    try:
        return path.resolve().is_relative_to(root.resolve())
    except (OSError, RuntimeError, ValueError):
        return False


def _opened_path(fd: int) -> Path | None:
    """The path the kernel gives an open descriptor (Linux), or None where it cannot tell."""
    try:
        return Path(os.readlink(f"/proc/self/fd/{fd}"))
    except OSError:
        return None


def read_bytes(
    path: Path | str, cap_bytes: int, *, root: Path | None = None, name: str | None = None
) -> bytes:
    """The whole file, at most ``cap_bytes`` bytes, read as described in the module's docstring.

    ``FileNotFoundError`` when it does not exist; :class:`UntrustedFileError` when it is not a
    regular file, lies (through a link or not) outside ``root``, or holds more than
    ``cap_bytes``; another ``OSError`` (a permission, say) as raised. ``name``: how messages
    name the file (by default its path)."""
    path = Path(path)
    shown = str(path) if name is None else name
    try:
        real = path.resolve(strict=True)
    except RuntimeError:  # a loop of links
        raise UntrustedFileError(f"{shown}: a loop of links; give the file itself") from None
    except ValueError:  # a NUL in the name
        raise UntrustedFileError(f"{shown!r}: not a file name (it holds a NUL)") from None
    if root is not None:
        real_root = root.resolve()
        if not real.is_relative_to(real_root):
            raise UntrustedFileError(
                f"{shown} leads to {real}, outside {real_root}, where this twin reads from; "
                "copy the file itself there instead of linking to it"
            )
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    flags |= getattr(os, "O_NOFOLLOW", 0)  # ``real`` has no link left; one swapped in is refused
    try:
        fd = os.open(real, flags)
    except OSError as e:
        if e.errno == errno.ELOOP:
            raise UntrustedFileError(
                f"{shown} changed into a link while opened; try again"
            ) from None
        raise
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = (
                "a FIFO"
                if stat.S_ISFIFO(st.st_mode)
                else "a device"
                if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode)
                else "a socket"
                if stat.S_ISSOCK(st.st_mode)
                else "a folder"
                if stat.S_ISDIR(st.st_mode)
                else "not a regular file"
            )
            raise UntrustedFileError(f"{shown} is {kind}, not a regular file; give a file")
        if root is not None:
            opened = _opened_path(fd)
            if opened is not None and not opened.is_relative_to(root.resolve()):
                raise UntrustedFileError(
                    f"{shown} was moved outside {root.resolve()} while opened; try again"
                )
        chunks: list[bytes] = []
        total = 0
        while True:
            chunk = os.read(fd, min(_CHUNK, cap_bytes + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
            if total > cap_bytes:
                raise UntrustedFileError(
                    f"{shown} holds more than {_mib(cap_bytes)}, the most this twin reads for "
                    "a file of its kind; give a smaller file"
                )
        return b"".join(chunks)
    finally:
        os.close(fd)


def read_text(
    path: Path | str, cap_bytes: int, *, root: Path | None = None, name: str | None = None
) -> str:
    """:func:`read_bytes` decoded as UTF-8 (a leading byte-order mark dropped); not UTF-8 is an
    :class:`NotTextError` naming the line and column where decoding failed."""
    data = read_bytes(path, cap_bytes, root=root, name=name)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = data[: e.start].count(b"\n") + 1
        col = e.start - (data.rfind(b"\n", 0, e.start) + 1) + 1
        raise NotTextError(
            f"{path if name is None else name}, line {line}, column {col}: not UTF-8 text; save the file as UTF-8"
        ) from None
