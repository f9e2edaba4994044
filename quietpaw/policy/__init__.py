"""The policy model (paper Sec. III-B..D): training config, methods, networks, conditioning, checkpoints, loading."""
