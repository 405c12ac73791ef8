"""The math core: pure numpy/scipy/cvxpy, no RL library imported here."""
