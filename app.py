"""The AFP cell digital twin: ``python app.py`` serves the web twin at http://127.0.0.1:8080.

``python app.py COMMAND --help`` for the commands: serve, run, plan, study, tune
(``twin/commands.py``; the ``afp-twin`` console script is the same). One simulation thread owns
pybullet; the viser page only shows snapshots of it.
"""

from __future__ import annotations

import sys

from twin.commands import exit_with, plots_headless
from twin.commands import main as _commands_main
from twin.web.serve import build_twin, serve  # stdlib at import: viser loads when serving

__all__ = ["main", "build_twin", "serve"]


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the process exit code (0 ok, 2 bad input, 1 internal failure)."""
    argv = sys.argv[1:] if argv is None else argv
    helper = None
    if plots_headless(argv):
        # Before the run's imports: forked now, the helper shares nothing but the interpreter and
        # has matplotlib loaded by the time the run needs it (twin/run/plot_helper.py).
        from twin.run.plot_helper import start_helper

        helper = start_helper(fork_only=True)
    try:
        return _commands_main(argv, helper)
    finally:
        if helper is not None:
            helper.stop()  # done with, or never used (a bad option, an error)


if __name__ == "__main__":
    exit_with(main())
