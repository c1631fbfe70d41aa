"""Resident memory around one refused load, measured in a fresh Python process.

``rss_around(setup, call)`` runs ``setup`` (imports, the bad file built, a valid file loaded once
so that imports and caches are warm), then reads VmRSS, resets the peak (``/proc/self/clear_refs``)
and runs ``call``, which must raise the loader's refusal; it returns the resident memory before,
after (both after a garbage collection) and at the peak in between [MB], and the message.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

_PROBE = """
import gc, json, re
from pathlib import Path

def _status(key):
    text = Path("/proc/self/status").read_text()
    return int(re.search(key + r":\\s+(\\d+)", text).group(1)) / 1024

{setup}
gc.collect()
Path("/proc/self/clear_refs").write_text("5")  # the peak starts again from here
before = _status("VmRSS")
try:
    {call}
except Exception as e:
    message = f"{{type(e).__name__}}: {{e}}"
else:
    message = "no refusal"
gc.collect()
print(json.dumps({{"before_mb": before, "after_mb": _status("VmRSS"),
                   "peak_mb": _status("VmHWM"), "message": message}}))
"""


def rss_around(setup: str, call: str, timeout_s: float = 120.0) -> dict[str, object]:
    """Run setup, then call (one line), in a new interpreter; the memory figures and message."""
    code = _PROBE.format(setup=textwrap.dedent(setup), call=call)
    r = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=timeout_s,
    )
    assert r.returncode == 0, r.stderr
    out: dict[str, object] = json.loads(r.stdout.strip().splitlines()[-1])
    return out
