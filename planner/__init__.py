"""Offline planning: relative trajectories and their files, built-in courses and mandrels, mesh
files, section courses, OTP (Eq. 19-31) and the feasibility preview (design.md §8).

It sits beside ``twin.control`` in the layers of design.md §13: above the plant, sensing,
kinematics and the model, which it uses to check a plan; below ``twin.run``.
"""
