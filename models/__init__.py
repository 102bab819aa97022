"""Robot descriptions (DH tables, error sets), vectorised kinematics and MJCF building."""
