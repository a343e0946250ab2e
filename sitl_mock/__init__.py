"""sitl_mock: a mock PX4 autopilot and a moving target, speaking MAVLink 2 over UDP.

Imports nothing from ``companion``, so the plant never shares the controller's bugs.

Layout (imports point downwards only)::

    __main__.py   the ``sitl-mock`` command line (thin)
    server.py     asyncio UDP edge, real-time / N x clock, link destinations
    launch.py     start a mock process on free ports (tests, end-to-end runs)
    autopilot.py  sans-I/O PX4 stand-in: receive(link, bytes) / advance(t_s) / data_to_send()
    commands.py   command protocol, setpoints, parameters, ping (handlers of autopilot)
    offboard.py   SET_ATTITUDE_TARGET / SET_POSITION_TARGET_LOCAL_NED acceptance
    modes.py      PX4 custom modes and what HOLD/TAKEOFF/LAND/RTL fly
    cascade.py    PX4-like P-PID-P position/attitude cascade
    telemetry.py  stream scheduler and message builders
    params.py     the PX4 parameters the mock implements (bytewise INT32 encoding)
    target.py     the moving target (reference (40)), sans-I/O
    truth.py      ground-truth JSON Lines writer
    estimate.py   what the telemetry reports: an EKF2-like estimate (delay, noise, drift)
    vehicle.py    thrust scale and lag, rate-loop delay and lag, motor limits, ground contact
    rateloop.py   PX4's rate PID, allocation and motor lag on SIH's inertia (rate_loop = "px4")
    dynamics.py   model (1)-(2) with the true mass and disturbance (41)
    geo.py        PX4's local-tangent-plane <-> lat/lon projection
    codec.py      MAVLink 2 framing, seq ownership, bad-frame counters
    config.py     frozen dataclasses from configs/mock.toml

For a deterministic in-process run, drive :class:`sitl_mock.autopilot.Autopilot` directly: feed
datagrams with ``receive(link, data)``, time with ``advance(t_s)``, collect ``data_to_send()``.
"""
