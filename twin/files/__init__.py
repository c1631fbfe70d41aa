"""Files from outside the twin: read only as regular files, inside their root, within a cap.

The lowest layer (design.md §13): the standard library only. Every loader above reads the files
it is given through :func:`read_bytes` or :func:`read_text`.
"""

from twin.files.untrusted import NotTextError, UntrustedFileError, inside, read_bytes, read_text

__all__ = ["NotTextError", "UntrustedFileError", "inside", "read_bytes", "read_text"]
