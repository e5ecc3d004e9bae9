"""Dynamixel Protocol 2.0: packet codec, the servo driver and the virtual servo chain."""
