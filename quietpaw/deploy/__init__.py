"""Deployment (paper Sec. IV-D): ONNX export, sim-to-sim, the Unitree Go2 bridge, the noise governor."""
