"""The View folder: the camera of this page (the mandrel, the whole cell), part names and frames,
and the legend of what the scene shows."""

from __future__ import annotations

from typing import Any

import numpy as np

from twin.web.panel.context import PanelContext, client_of

__all__ = ["ViewFolder", "CELL_VIEW", "LEGEND"]

CELL_VIEW = ((-0.3, -4.0, 2.1), (1.2, -0.85, 0.5))
"""The camera a page starts with (position, look-at point in F_pb) [m]: from the sensor bar's
side, high enough to see over it; mandrel, head, both robots and the bar in view."""

LEGEND = (
    "**Scene.** Reflectors: green = seen by both cameras in the last measurement, red = hidden, "
    "grey = not measured yet. Course (moves with the stage): blue = desired, or the colour of a "
    "feasibility finding (Plan preview); light blue lines = the planned tows' edges. Laid tow "
    "(a ribbon one tow wide on the part, coloured by the deviation chosen in Tow and ply): "
    "green within its tolerance, orange up to twice, red beyond; across a ply, red ticks = gaps "
    "and magenta ticks = overlaps beyond tolerance. Without a mandrel the laid course is a line: "
    "green under 0.2 mm of error, yellow under 1 mm, red above. "
    "Frames: F_pb (world), F_ps (sensor), F_ref (stage), F_se (head tip), the arm's "
    "base as calibrated (thin) and as it truly is (red origin). In Compare, the methods not shown "
    "are translucent heads in their plot colours."
)


class ViewFolder:
    """The View folder's widgets (built inside it) and what they do."""

    def __init__(self, ctx: PanelContext, gui: Any) -> None:
        self.ctx = ctx
        self.look_mandrel = gui.add_button("Look at the mandrel (this page)")
        self.look_cell = gui.add_button("Look at the whole cell (this page)")
        self.show_names = gui.add_checkbox("Show part names", True)
        self.show_frames = gui.add_checkbox(
            "Show frames F_ps, F_pb, F_sb (nominal and true), F_ref, F_se", True
        )
        gui.add_markdown(LEGEND)
        scene = ctx.scene

        @self.show_frames.on_update
        def _(_: Any) -> None:
            for h in scene.frames.values():
                h.visible = self.show_frames.value

        @self.show_names.on_update
        def _(_: Any) -> None:
            for h in scene.part_labels:
                h.visible = self.show_names.value

        def look(event: Any, position: tuple[float, ...], look_at: tuple[float, ...]) -> None:
            client = client_of(event)
            if client is None:
                return
            cam: Any = client.camera
            with client.atomic():
                cam.up_direction = (0.0, 0.0, 1.0)
                cam.position = position
                cam.look_at = look_at

        @self.look_mandrel.on_click
        def _(event: Any) -> None:
            # From the sensor bar's side as the whole-cell view, 1.4 m from the mandrel's middle.
            target = np.array([0.0, 0.0, ctx.cell.leader.home_height_m + 0.25])
            back = np.subtract(CELL_VIEW[0], CELL_VIEW[1])
            eye = target + 1.4 * back / np.linalg.norm(back)
            look(event, tuple(eye.tolist()), tuple(target.tolist()))

        @self.look_cell.on_click
        def _(event: Any) -> None:
            look(event, *CELL_VIEW)
