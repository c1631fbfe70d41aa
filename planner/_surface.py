"""Stands in for the compiled module of the same name (planner/_surface.c, built by setup.py) where
it was not built: Python imports a built extension module before a source file of the same name,
so this file runs only without one, and says so. planner/surface.py then runs its numpy reference.
The compiled function's signature is in _surface.pyi."""

raise ImportError(
    "planner._surface was not compiled (no C compiler at install); the numpy reference runs"
)
