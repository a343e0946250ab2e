"""companion: PX4/MAVLink offboard companion flying the event-triggered fuzzy tracking controller."""

__version__ = "0.1.0"
