"""The training loop (paper Alg. 1, Sec. III-D): runner, trainer, PID Lagrange multipliers, storage, PPO-Lagrangian."""
