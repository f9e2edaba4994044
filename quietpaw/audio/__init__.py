"""Audio (paper Sec. IV-A hardware set-up): dB SPL from recordings and a simulated microphone."""
