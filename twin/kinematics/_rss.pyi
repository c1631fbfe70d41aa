# Signatures of the compiled module twin/kinematics/_rss.c (see its header for the layouts).
from typing import Any

def fk(geometry: Any, q: Any, guess: Any, tol_m: float, max_iter: int, out: Any) -> int: ...
def ik(
    geometry: Any,
    pose: Any,
    branch: float,
    margin: float,
    lo: float,
    hi: float,
    check_limits: bool,
    q: Any,
) -> int: ...
def rods(geometry: Any, q: Any, T: Any, out: Any) -> None: ...
