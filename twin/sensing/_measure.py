"""Stands in for the compiled module of the same name (twin/sensing/_measure.c, built by setup.py)
where it was not built: Python imports a built extension module before a source file of the same
name, so this file runs only without one, and says so. twin/sensing/sensor.py then runs its
numpy reference. The compiled functions' signatures are in _measure.pyi."""

raise ImportError(
    "twin.sensing._measure was not compiled (no C compiler at install); the numpy reference runs"
)
