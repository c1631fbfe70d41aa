"""The AFP cell digital twin (design.md §13): one sub-package per layer, imports only downwards.

    twin.web                      the viser page: session thread, scene, panel
    twin.run                      scenarios, courses, the closed loop, metrics, reports, the CLI
    planner | twin.control        offline planning (OTP, feasibility) | the coordination methods
    twin.sensing | twin.plant     sensor, filters, observer | the pybullet plant
    twin.kinematics               serial arm and 6-RSS
    twin.model                    frames, the cell, injected errors, ranges, the control interval

An import-linter contract in pyproject.toml states this order and ``make test`` checks it.
"""
