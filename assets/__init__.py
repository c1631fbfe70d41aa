"""The generated assets: the robot descriptions the plant loads (``robots/``) and the built-in
mandrels' meshes (``mandrels/``), written by ``make assets`` (``generate.py``). Installed as the
package ``twin.assets`` (setup.py maps it here), so the code finds them through
``importlib.resources`` wherever the twin is installed.
"""
