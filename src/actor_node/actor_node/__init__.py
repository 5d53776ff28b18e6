"""Pinocchio IK, Ruckig trajectories, grasping with a stability predictor, pushing."""
