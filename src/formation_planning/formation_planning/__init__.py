"""Sampled risk maps, global minimum-risk planner, local risk-cost planner with probabilistic field of view."""
