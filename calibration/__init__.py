"""Model radians to servo ticks, full-size to rig scaling, and the `trex` CLI.

This package is the composition root: it is the one layer that knows both the model
(`sim`) and the servos (`hw`), so the command-line front end that wires them lives here.
"""
