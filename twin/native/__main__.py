"""``python -m twin.native``: which arithmetic this installation runs, one line (the Makefile's
"arithmetic:" line), with any kernel not built named on stderr by the warning."""

from twin.native import arithmetic

print(f"arithmetic: {arithmetic()}")
