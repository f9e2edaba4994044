"""QuietPaw: noise-conditioned quadruped locomotion (CNCP) for the Unitree Go2.

One policy pi(a | s, epsilon) whose footstep noise is set at run time by epsilon in
[0, 1] (0 = quietest, 1 = unconstrained), trained with PPO-Lagrangian and per-environment
PID multipliers as in the paper (Sec. III), plus its baselines, evaluation, export,
deployment and audio analysis.
"""

__version__ = "0.1.0"
