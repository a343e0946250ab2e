"""Sans-I/O MAVLink layer: codec (frames <-> messages), events, session, geodesy.

Nothing in this package opens a socket, reads a clock or starts a task; the driver
passes bytes and time in and takes bytes and events out (h11 / websockets style).
"""
