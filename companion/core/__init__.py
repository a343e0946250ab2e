"""Pure control core: no I/O, no clock, no sockets. State in, command out, time step passed in."""
