"""The locomotion task (paper Sec. III-A, IV-A): commands, gait, observations, rewards, the noise cost."""
