"""Replaying and identifying a cell's logs (design.md §17): the log's course and the cell to
replay against (``log_course``), the measured experiment table (``measured``), the twin's
fidelity when its plant is driven by the log's commands (``fidelity``), the estimate of the
cell's errors (``identify``), and their commands (``cli``)."""
