"""QuietPaw: noise-conditioned quadruped locomotion (CNCP) for the Unitree Go2.

One policy pi(a | s, epsilon) whose footstep noise is set at run time by epsilon in
[0, 1] (0 = quietest, 1 = unconstrained), trained with PPO-Lagrangian and per-environment
PID multipliers as in the paper (Sec. III), plus its baselines, evaluation, export,
deployment and audio analysis.
"""

__version__ = "0.1.0"

__all__ = ["train", "evaluate", "export"]  # quietpaw.api's, loaded on first use (torch and mujoco stay unloaded)


def __getattr__(name: str):
    if name in __all__:
        from quietpaw import api

        return getattr(api, name)
    raise AttributeError(f"module 'quietpaw' has no attribute {name!r}")
