"""Stands in for the compiled module of the same name (twin/plant/_sight.c, built by setup.py)
where it was not built: Python imports a built extension module before a source file of the same
name, so this file runs only without one, and says so. twin/plant/sight.py then leaves every line
of sight to pybullet. The compiled functions' signatures are in _sight.pyi."""

raise ImportError("twin.plant._sight was not compiled (no C compiler at install); pybullet decides")
