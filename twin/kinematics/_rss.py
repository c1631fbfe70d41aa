"""Stands in for the compiled module of the same name (twin/kinematics/_rss.c, built by
setup.py) where it was not built: Python imports a built extension module before a source file
of the same name, so this file runs only without one, and says so. twin/kinematics/rss.py then
runs its Python kinematics. The compiled functions' signatures are in _rss.pyi."""

raise ImportError(
    "twin.kinematics._rss was not compiled (no C compiler at install); the Python kinematics run"
)
