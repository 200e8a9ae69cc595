"""Gait generators: each returns a solution object and a `gaitsim.trajectory.GaitTrajectory`."""
