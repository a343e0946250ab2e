"""In-process lockstep simulation of the controller and the plant."""
