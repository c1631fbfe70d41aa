"""Where a twin's page lives: the whole server, or one visitor's page.

A ``Host`` gives the panel and the scene what they build on (``gui``, ``scene``, ``atomic``,
``flush``) and the pages their notices go to (``get_clients``):

* ``Host(server)``: every page shares the server's GUI and scene (one twin for all);
* ``Host(server, client)``: one page's own GUI and scene (a visitor's own twin: nothing of it is
  seen on another page);
* ``Host(server, client, shared_scene=True)``: one page's own panel over the server's scene and
  one twin shared by every page (presenter mode: each page its own panel, the presenter's the
  one that changes the twin), notices reaching every page.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

import viser

__all__ = ["Host"]


class Host:
    """The GUI and scene a twin's panel builds on, and the pages it tells."""

    def __init__(
        self,
        server: viser.ViserServer,
        client: viser.ClientHandle | None = None,
        shared_scene: bool = False,
    ) -> None:
        self.server = server
        self.client = client
        self.shared_scene = shared_scene
        self.gui: viser.GuiApi = server.gui if client is None else client.gui
        self.scene: viser.SceneApi = (
            server.scene if client is None or shared_scene else client.scene
        )

    @property
    def own_page(self) -> bool:
        """The panel is one page's own (not the server's, shared by every page)."""
        return self.client is not None

    def get_clients(self) -> dict[int, viser.ClientHandle]:
        """The pages this twin's notices go to: its own page, or every page when the twin is
        shared."""
        if self.client is None or self.shared_scene:
            return dict(self.server.get_clients())
        live = self.server.get_clients()
        return {self.client.client_id: self.client} if self.client.client_id in live else {}

    @contextlib.contextmanager
    def atomic(self) -> Iterator[None]:
        """Updates sent together (to the scene's pages)."""
        owner: Any = self.server if self.client is None or self.shared_scene else self.client
        with owner.atomic():
            yield

    def flush(self) -> None:
        """Send what is queued now."""
        owner: Any = self.server if self.client is None else self.client
        owner.flush()

    def get_port(self) -> int:
        return int(self.server.get_port())
