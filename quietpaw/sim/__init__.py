"""Simulator layer (paper Sec. IV-A set-up): the engine interface and its MuJoCo batch implementation."""
