"""Simulated teachers and the pilot study they take part in, and the sample-size planner."""
