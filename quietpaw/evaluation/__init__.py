"""Evaluation (paper Sec. IV-B, IV-C): the rollout grid, Pareto metrics, tables and figures."""
