"""File I/O every command shares: the input-error type, input limits, the one bounded JSON / TOML
reader, names escaped for TOML and XML, and the output guard with its whole-file writers.

The file *formats* (measurement CSV and sidecar, pose files, robot TOML, URDF / MJCF) live with
the robot models in ``calsim.models`` and are read and written through this package. It imports
nothing of calsim's own, so every other package may build on it (docs/design.md, "Layout").
"""
