# Signatures of the compiled module twin/sensing/_measure.c (see its header for the layouts).
from typing import Any

def geometry(
    params: Any,
    objects: Any,
    poses: Any,
    n: int,
    n_platform: int,
    pts: Any,
    uv: Any,
    ok: Any,
    ray_from: Any,
    ray_to: Any,
) -> int: ...
def select(
    ok: Any,
    n: int,
    n_platform: int,
    m: int,
    blocked: Any,
    uv_all: Any,
    noisy: bool,
    noise: Any,
    model_all: Any,
    uv: Any,
    model: Any,
) -> int: ...
def triangulate(
    cams: Any, uv: Any, model: Any, m: int, split: int, tri: Any, moments: Any
) -> None: ...
def fit(moments: Any, o: int, model: Any, tri: Any, lo: int, hi: int, T: Any) -> float: ...
