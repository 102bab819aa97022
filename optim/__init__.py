"""Identification: the problem, identifiers, identifiability and metrics."""
