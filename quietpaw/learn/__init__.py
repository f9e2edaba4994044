"""Learning (paper Sec. III-B..D): networks, PID Lagrange multipliers, rollout storage, PPO-Lagrangian."""

# The trainable methods (see `quietpaw.learn.methods`); here so the CLI can list them without torch.
METHOD_NAMES = ("cncp", "conc", "rc", "saferl", "morl", "ppo")
