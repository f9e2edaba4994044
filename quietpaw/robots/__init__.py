"""The robots QuietPaw drives, one description module each (paper Sec. IV-A hardware).

A description holds the robot's own facts -- joint and foot order, motor order, limits, default pose, the
action width -- in plain Python and numpy, so every layer above (sim, task, audio, deploy) reads the same
numbers without importing MuJoCo. Today there is one: `quietpaw.robots.go2`.
"""
