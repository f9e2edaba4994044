"""The locomotion task (paper Sec. III-A, IV-A): commands, gait, curricula, observations, rewards, the noise cost."""
