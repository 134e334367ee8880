"""The problem as data: every dataclass a YAML file loads (Drake's ``yaml_load_typed``).

:class:`~drake_collab.schema.scenario.Scenario` holds the whole problem; the others are its
parts: the robot's source, the cell, the cost weights, the solver, clearance and bounds settings.
Nothing here builds a Drake diagram or runs a solver.
"""
