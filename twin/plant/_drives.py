"""Stands in for the compiled module of the same name (twin/plant/_drives.c, built by setup.py)
where it was not built: Python imports a built extension module before a source file of the same
name, so this file runs only without one, and says so. twin/plant/plant.py then runs its numpy
reference. The compiled function's signature is in _drives.pyi."""

raise ImportError(
    "twin.plant._drives was not compiled (no C compiler at install); the numpy reference runs"
)
