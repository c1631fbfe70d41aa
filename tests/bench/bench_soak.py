"""Soak benchmark (not a test): malformed and valid uploads through a real browser, then headless
runs, with the server's and the runner's memory and open files before and after.

Run: ``python -m tests.bench.bench_soak`` (about 5 minutes). Part 1 starts ``app.py`` (as a user
would) and sends, in two passes, 100 malformed uploads (bad CSV cells, bad JSON, binary garbage,
unknown extensions, empty files, oversize files, garbage meshes, flat meshes) and 10 valid
trajectories each through Debian's Chromium, waiting after every upload for its notification;
it reads the server's resident memory (VmRSS) and open file descriptors from /proc before, after
the first pass and after the second. Part 2 runs 50 closed loops in this process with TMPDIR
pointed at an empty folder and reports the same figures and the files left there. Part 3 (issue
35's bombs; ``python -m tests.bench.bench_soak bombs`` runs it alone, about a minute) starts
``app.py`` again and sends, in three rounds, the GLB instancing bomb (one 10,000-triangle mesh
placed by 1,000 nodes) through the page, a lying upload over a raw websocket (1,000 B announced,
120 parts of 1 MiB sent) and a study folder whose plot is a PNG of 12,000 x 12,000 px, opened in
the Studies folder; it reads the server's resident memory before and after each refusal (the
first round warms the paths up; the issue asks that after a refusal memory comes back within
20 MB of where it was).
"""

from __future__ import annotations

import json
import os
import re
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from tests.browser import CHROMIUM, CHROMIUM_ARGS, app_server, upload_input
from tests.fuzz import bad_files


def _proc(pid: int | str) -> dict[str, float]:
    status = Path(f"/proc/{pid}/status").read_text()
    rss_kb = int(re.search(r"VmRSS:\s+(\d+)", status).group(1))  # type: ignore[union-attr]
    return {"rss_mb": round(rss_kb / 1024, 1), "open_fds": len(os.listdir(f"/proc/{pid}/fd"))}


def _csv(rows: list[str]) -> bytes:
    return ("t_s,x_mm,y_mm,z_mm,gamma_deg,beta_deg,alpha_deg\n" + "\n".join(rows) + "\n").encode()


def _malformed(i: int) -> tuple[int, str, bytes]:
    """(button: 0 trajectory, 1 mandrel), name, bytes: one of ten kinds of bad upload."""
    kind = i % 10
    if kind == 0:
        return 0, f"cell_{i}.csv", _csv(["0,60,0,255,0,0,0", f"1,61,oops{i},255,0,0,0"])
    if kind == 1:
        return (
            0,
            f"units_{i}.json",
            b'{"units": {"length": [], "angle": "deg"}, "t_s": [0, 1], "pose": [[0,0,0,0,0,0],[1,1,1,1,1,1]]}',
        )
    if kind == 2:
        return 0, f"garbage_{i}.csv", os.urandom(4096)
    if kind == 3:
        return 0, f"course_{i}.txt", b"t_s\n0\n"
    if kind == 4:
        return 0, f"empty_{i}.csv", b""
    if kind == 5:
        return 0, f"fast_{i}.csv", _csv(["0,60,0,255,0,0,0", "0.03,90,0,255,0,0,0"])
    if kind == 6:
        return (
            0,
            f"huge_cell_{i}.csv",
            _csv(["0,60,0,255,0,0,0", "1," + "9" * 200_000 + "x,0,255,0,0,0"]),
        )
    if kind == 7:
        return 1, f"garbage_{i}.stl", os.urandom(8192)
    if kind == 8:
        flat = (
            b"solid s\n"
            + b"facet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 100 0 0\nvertex 100 100 0\nendloop\nendfacet\n"
            + b"endsolid s\n"
        )
        return 1, f"flat_{i}.stl", flat
    return 0, f"oversize_{i}.csv", b"#" * (21 * 1024 * 1024)


def _valid(i: int) -> bytes:
    from planner.courses import semicircle

    tr = semicircle(height=0.245 + 0.001 * (i % 10))
    rows = [
        ",".join(f"{v:.9g}" for v in (t, *(p[:3] * 1e3), *(p[3:] * 57.29577951308232)))
        for t, p in zip(tr.t, tr.poses, strict=True)
    ]
    return _csv(rows)


_BUTTONS = ("Upload trajectory", "Upload mandrel")
"""The labels of the two upload buttons part 1 uses (0: trajectory, 1: mandrel)."""


def _browser_pass(page: Any, start: int) -> None:
    for i in range(start, start + 100):
        button, name, data = _malformed(i)
        upload_input(page, _BUTTONS[button]).set_input_files(
            {"name": name, "mimeType": "application/octet-stream", "buffer": data}
        )
        page.get_by_text(re.compile(r"(Trajectory|Mandrel) refused")).first.wait_for(
            timeout=120_000
        )
        page.get_by_text(name, exact=False).first.wait_for(timeout=120_000)
        if i % 10 == 9:  # a valid one every ten
            upload_input(page, _BUTTONS[0]).set_input_files(
                {"name": f"valid_{i}.csv", "mimeType": "text/csv", "buffer": _valid(i)}
            )
            page.get_by_text(re.compile(rf"course: valid_{i}\.csv on")).wait_for(
                state="attached", timeout=120_000
            )
            page.get_by_text(re.compile(r"^status: ready")).wait_for(timeout=120_000)


def browser_soak() -> dict[str, Any]:
    """Two passes of 100 malformed + 10 valid uploads against a running app.py."""
    from playwright.sync_api import sync_playwright

    with app_server() as (url, proc), sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1100, "height": 760})
        page.goto(url)
        page.get_by_text(re.compile(r"^status: ready")).wait_for(timeout=120_000)
        before = _proc(proc.pid)
        t0 = time.perf_counter()
        _browser_pass(page, 0)
        after1 = _proc(proc.pid)
        _browser_pass(page, 100)
        after2 = _proc(proc.pid)
        wall = time.perf_counter() - t0
        alive = proc.poll() is None
        browser.close()
    return {"bench": "soak_web", "uploads": 220, "wall_s": round(wall, 1), "server_alive": alive,
            "before": before, "after_pass_1": after1, "after_pass_2": after2,
            "growth_in_pass_2_mb": round(after2["rss_mb"] - after1["rss_mb"], 1)}  # fmt: skip


def headless_soak(runs: int = 50) -> dict[str, Any]:
    """50 short closed loops in this process, TMPDIR pointed at an empty folder."""
    tmp = Path(tempfile.mkdtemp(prefix="soak_tmp_"))
    saved = os.environ.get("TMPDIR")
    os.environ["TMPDIR"] = str(tmp)
    tempfile.tempdir = None  # read TMPDIR again
    from twin.run import Scenario, prepare_scenario, run_method

    prep = prepare_scenario(Scenario(duration_s=1.5, settle_s=0.5, hold_s=1.0))
    run_method(prep, "pblf")  # warm: imports, caches
    before = _proc("self")
    t0 = time.perf_counter()
    for i in range(runs):
        run_method(prep, ("pblf", "pblf_ff", "nonc", "sots")[i % 4])
        if i == runs // 2 - 1:
            half = _proc("self")
    after = _proc("self")
    left = sorted(p.name for p in tmp.iterdir())
    if saved is None:
        os.environ.pop("TMPDIR")
    else:
        os.environ["TMPDIR"] = saved
    tempfile.tempdir = None
    if not left:
        tmp.rmdir()
    return {"bench": "soak_headless", "runs": runs, "wall_s": round(time.perf_counter() - t0, 1),
            "before": before, "after_half": half, "after": after,
            "growth_in_second_half_mb": round(after["rss_mb"] - half["rss_mb"], 1), "temp_files_left": left}  # fmt: skip


def _study_with_a_png_bomb(root: Path, r: int) -> Path:
    """A results folder under root whose one plot is a 12,000 x 12,000 px PNG (140 kB), its
    study file named after the round (the page's summary shows it)."""
    out = root / f"bomb_study_{r}"
    out.mkdir()
    files = bad_files.results_folder_files()
    doc = json.loads(files["study.json"])
    doc["plots"] = ["metrics_latency_ms.png"]
    doc["study_file"] = f"round_{r}.toml"
    (out / "study.json").write_text(json.dumps(doc))
    (out / "results.csv").write_bytes(files["results.csv"])
    (out / "metrics_latency_ms.png").write_bytes(bad_files.png_bomb())
    return out


def _lying_upload(url: str, label: str = "Upload trajectory (CSV/JSON)") -> None:
    """Over a websocket of its own (the page's Origin, so the guard lets it in), announce a
    file of 1,000 B to the upload button named label and send 120 parts of 1 MiB."""
    import socket
    import uuid
    from urllib.parse import urlparse

    import msgspec.msgpack
    import viser
    import websockets.sync.client
    import websockets.typing
    import zstandard

    port = urlparse(url).port
    assert port is not None
    sock = socket.create_connection(("127.0.0.1", port), timeout=30)
    with websockets.sync.client.connect(
        f"ws://127.0.0.1:{port}/",
        sock=sock,
        origin=websockets.typing.Origin(f"http://127.0.0.1:{port}"),
        subprotocols=[websockets.typing.Subprotocol(f"viser-v{viser.__version__}")],
        max_size=None,
        open_timeout=30,
    ) as ws:
        button = None
        unzip = zstandard.ZstdDecompressor()
        deadline = time.monotonic() + 60
        while button is None and time.monotonic() < deadline:
            raw = ws.recv(timeout=30)
            assert isinstance(raw, bytes)
            size, packed = int.from_bytes(raw[:8], "little"), int.from_bytes(raw[8:16], "little")
            inner = msgspec.msgpack.decode(unzip.decompress(raw[16 : 16 + packed], size))
            for m in inner.get("messages", []):
                props = m.get("props") if isinstance(m, dict) else None
                if isinstance(props, dict) and props.get("label") == label:
                    button = m["uuid"]
        assert button is not None, f"no upload button {label!r} on the page"
        transfer = uuid.uuid4().hex
        start = {"type": "FileTransferStartUpload", "source_component_uuid": button,
                 "transfer_uuid": transfer, "filename": "liar.csv", "mime_type": "text/csv",
                 "part_count": 120, "size_bytes": 1_000}  # fmt: skip
        ws.send(msgspec.msgpack.encode(start))
        part = b"x" * (1 << 20)
        for i in range(120):
            ws.send(msgspec.msgpack.encode({"type": "FileTransferPart", "source_component_uuid": button,
                                            "transfer_uuid": transfer, "part_index": i, "content": part}))  # fmt: skip
        time.sleep(1.0)  # the server handles what it was sent before the socket closes


def bomb_soak(rounds: int = 3) -> dict[str, Any]:
    """Each of issue 35's three bombs, ``rounds`` times, against a running app.py; the server's
    memory before and after each refusal."""
    from playwright.sync_api import sync_playwright

    root = Path(tempfile.mkdtemp(prefix="soak_bombs_"))
    studies = [_study_with_a_png_bomb(root, r) for r in range(rounds)]
    glb = bad_files.instancing_bomb()
    figures: dict[str, list[tuple[float, float]]] = {
        "glb_bomb": [],
        "lying_upload": [],
        "png_bomb": [],
    }
    with app_server("--studies-root", str(root)) as (url, proc), sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1100, "height": 760})
        page.goto(url)
        page.get_by_text(re.compile(r"^status: ready")).wait_for(timeout=120_000)
        page.get_by_text("Studies", exact=True).first.click()
        field = page.locator("xpath=//label[text()='Results folder']/following::input[1]")
        start = _proc(proc.pid)
        t0 = time.perf_counter()
        for r in range(rounds):
            before = _proc(proc.pid)["rss_mb"]
            upload_input(page, "Upload mandrel").set_input_files(
                {"name": f"bomb_{r}.glb", "mimeType": "model/gltf-binary", "buffer": glb}
            )
            page.get_by_text(f"bomb_{r}.glb: 10,000,000 triangles", exact=False).first.wait_for(
                timeout=120_000
            )
            figures["glb_bomb"].append((before, _proc(proc.pid)["rss_mb"]))
            before = _proc(proc.pid)["rss_mb"]
            _lying_upload(url)
            figures["lying_upload"].append((before, _proc(proc.pid)["rss_mb"]))
            before = _proc(proc.pid)["rss_mb"]
            field.fill(str(studies[r]))
            field.press("Enter")
            page.get_by_role("button", name="Open the study").click()
            page.get_by_text(f"round_{r}.toml").first.wait_for(timeout=60_000)
            page.get_by_text("Study opened, its plot not shown").first.wait_for(timeout=60_000)
            figures["png_bomb"].append((before, _proc(proc.pid)["rss_mb"]))
        wall = time.perf_counter() - t0
        end = _proc(proc.pid)
        alive = proc.poll() is None
        browser.close()
    for study in studies:
        for name in ("study.json", "results.csv", "metrics_latency_ms.png"):
            (study / name).unlink()
        study.rmdir()
    root.rmdir()
    growth = {k: [round(b - a, 1) for a, b in v] for k, v in figures.items()}
    return {"bench": "soak_bombs", "rounds": rounds, "wall_s": round(wall, 1),
            "server_alive": alive, "before": start, "after": end,
            "rss_mb_before_after": {k: v for k, v in figures.items()},
            "growth_per_refusal_mb": growth,
            "worst_growth_after_first_round_mb": max(g for v in growth.values() for g in v[1:])}  # fmt: skip


def main() -> None:
    """Print one JSON line per part (``bombs`` as the argument: part 3 alone)."""
    if sys.argv[1:] == ["bombs"]:
        print(json.dumps(bomb_soak()), flush=True)
        return
    print(json.dumps(browser_soak()), flush=True)
    print(json.dumps(headless_soak()), flush=True)
    print(json.dumps(bomb_soak()), flush=True)


if __name__ == "__main__":
    main()
