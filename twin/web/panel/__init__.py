"""The web twin's control panel, one module per folder (design.md §14).

``Panel`` (``panel.py``) builds the folders in order and copies the session's snapshots into them:
Run (``run_folder``), Plots (``plots``), Results, Course and mandrel (``course_folder``),
Injected errors, Tow and ply and Timing (``option_folders``, their fields from the option table
through ``apply_folder``), Gains (``gains_folder``), Plan preview (``plan_folder``), Studies
(``twin.web.studies_view``) and View (``view_folder``). What every folder shares (the server,
the scene, the session, the notifications) is ``context.PanelContext``.
"""

from twin.web.panel.panel import Panel
from twin.web.panel.run_folder import method_labels
from twin.web.panel.view_folder import CELL_VIEW

__all__ = ["Panel", "CELL_VIEW", "method_labels"]
