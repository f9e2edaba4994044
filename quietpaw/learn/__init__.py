"""Learning (paper Sec. III-B..D): networks, PID Lagrange multipliers, rollout storage, PPO-Lagrangian."""
