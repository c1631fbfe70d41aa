"""Stands in for the compiled module of the same name (twin/kinematics/_serial.c, built by
setup.py) where it was not built: Python imports a built extension module before a source file
of the same name, so this file runs only without one, and says so. twin/kinematics/serial.py then
runs its Python chain and iteration. The compiled functions' signatures are in _serial.pyi."""

raise ImportError(
    "twin.kinematics._serial was not compiled (no C compiler at install); the Python chain runs"
)
