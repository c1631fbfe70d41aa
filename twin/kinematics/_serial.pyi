# Signatures of the compiled module twin/kinematics/_serial.c (see its header for the layouts).
from typing import Any

def fk_jacobian(joints: Any, head: Any, q: Any, T: Any, J: Any | None) -> None: ...
def links(joints: Any, q: Any, base: Any, out: Any) -> None: ...
def ik(
    joints: Any,
    head: Any,
    target: Any,
    q: Any,
    tol_m: float,
    tol_rad: float,
    max_iter: int,
    J: Any,
) -> tuple[int, int, float]: ...
