"""The web twin (design.md §14): the simulation session, the 3D scene, the control panel, the
snapshots between them, and the page's guards (origin checks, user text shown as text)."""
