"""A virtual Dynamixel Protocol 2.0 chain behind a pseudo-terminal.

`dynamixel_sdk.PortHandler(path)` opens the pty like a USB adapter; the real SDK code
path runs unchanged against stateful servos with X-series control-table rules, a servo
plant (or a plug-in plant such as the MuJoCo rig twin) and fault injection.
"""
