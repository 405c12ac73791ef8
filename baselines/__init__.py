"""Baselines on the ilqg-envs suite: the inverse-LQG expert, stable-baselines3 agents, metrics."""
