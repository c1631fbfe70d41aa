# Signature of the compiled module twin/kinematics/_rss_fk.c (see its header for the layout).
from typing import Any

def fk(geometry: Any, q: Any, guess: Any, tol_m: float, max_iter: int, out: Any) -> int: ...
