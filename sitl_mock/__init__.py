"""sitl_mock: a mock PX4 autopilot speaking MAVLink 2 over UDP, with the paper's plant.

It imports nothing from ``companion``, so the plant never shares the controller's bugs.
"""
