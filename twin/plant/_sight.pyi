# Signatures of the compiled module twin/plant/_sight.c (see its header for the layouts).
from typing import Any

def classify(
    planes: Any,
    pieces: Any,
    frames: Any,
    a: Any,
    b: Any,
    n: int,
    eps: float,
    blocked: Any,
    undecided: Any,
    ua: Any,
    ub: Any,
) -> int: ...
def turned(origins: Any, q: Any, k: int, c: int, out: Any) -> None: ...
def posed(pq: Any, c: int, out: Any) -> None: ...
