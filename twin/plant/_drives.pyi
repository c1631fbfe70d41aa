# Signature of the compiled module twin/plant/_drives.c (see its header for the layout).
from typing import Any

def drive_step(
    target: Any,
    drive: Any,
    gain: Any,
    cap: Any,
    vmax: Any,
    lo: Any,
    hi: Any,
    q: Any,
    h: float,
    speed: Any,
    pos: Any,
) -> None: ...
