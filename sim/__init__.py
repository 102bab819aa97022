"""The MuJoCo virtual laser tracker: pose sampling, measurement, noise."""
