"""Radio link profiles: configs/links/NAME.toml into frozen, validated dataclasses.

A profile describes one emulated link between the companion and the autopilot (see
companion/linkemu/channel.py for what each value does)::

    [link]          capacity_bytes_s, duplex ("full": one air time budget per direction;
                    "half": both directions share one), description, air ("queue" or
                    "tdm": SiK's TDM windows), tdm_air_rate_kbit_s, tdm_max_window_ms,
                    serial_bytes_s
    [uplink]        companion -> autopilot: queue_bytes, latency_ms, jitter_ms, loss,
                    burst_p_enter, burst_p_exit, burst_loss_good, burst_loss_bad
    [downlink]      autopilot -> companion: the same keys
    [radio_status]  optional: a SiK-like RADIO_STATUS (msg 109) towards the companion

Loading refuses unknown and missing keys, wrong types and values out of range with a message
naming the file and the key (the same checks as companion/config.py); ``extends =
"other.toml"`` states only what differs from another profile.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from companion.config import ConfigError, _read_toml, _spec, build_table

PROFILE_DIR = Path(__file__).resolve().parents[2] / "configs" / "links"


@dataclass(frozen=True, slots=True)
class LinkSection:
    """The air channel as a whole."""

    capacity_bytes_s: float = _spec(nonneg=True)  # B/s of datagram bytes on air, 0 = unlimited
    duplex: str = _spec(choices=("full", "half"))  # half: both directions share the capacity
    description: str = _spec(required=False, default="")
    # B/s: PX4's MAV_X_RATE on the port the radio hangs on; PX4 slows its streams to fit it
    # (Mavlink::update_rate_mult), and `companion demo --link` gives it to the mock; 0 = none
    autopilot_data_rate_bytes_s: float = _spec(nonneg=True, required=False, default=0.0)
    # how air time is shared: "queue" (each datagram's air time by capacity_bytes_s, waiting
    # latency + U(0, jitter)) or "tdm" (half duplex: a SiK radio pair's windows and yields,
    # companion/linkemu/tdm.py after the firmware's tdm.c)
    air: str = _spec(choices=("queue", "tdm"), required=False, default="queue")
    tdm_air_rate_kbit_s: int = _spec(required=False, default=64)  # SiK's AIR_SPEED, kbit/s
    tdm_max_window_ms: int = _spec(required=False, default=131)  # SiK's MAX_WINDOW, ms
    # B/s of the UART between each radio and its host (TDM); 0 = capacity_bytes_s
    serial_bytes_s: float = _spec(nonneg=True, required=False, default=0.0)


@dataclass(frozen=True, slots=True)
class DirectionProfile:
    """One direction of the link; probabilities are per datagram."""

    queue_bytes: int = _spec()  # B waiting or on air before tail drop; 0 = unlimited
    latency_ms: float = _spec(nonneg=True)  # ms, one-way delay after the datagram's air time
    jitter_ms: float = _spec(nonneg=True)  # ms, extra delay uniform in [0, jitter]; in order
    loss: float = _spec(nonneg=True)  # independent loss probability
    # Gilbert-Elliott burst loss (a two-state Markov chain stepped per datagram on air):
    burst_p_enter: float = _spec(nonneg=True, required=False, default=0.0)  # P(good -> bad)
    burst_p_exit: float = _spec(nonneg=True, required=False, default=1.0)  # P(bad -> good)
    burst_loss_good: float = _spec(nonneg=True, required=False, default=0.0)  # loss P in good
    burst_loss_bad: float = _spec(nonneg=True, required=False, default=0.0)  # loss P in bad

    @property
    def latency_s(self) -> float:
        return self.latency_ms / 1000.0

    @property
    def jitter_s(self) -> float:
        return self.jitter_ms / 1000.0


@dataclass(frozen=True, slots=True)
class RadioStatusConfig:
    """RADIO_STATUS (109) as the companion's own SiK radio reports it (not sent over the air)."""

    enabled: bool = _spec(required=False, default=False)
    period_s: float = _spec(positive=True, required=False, default=1.0)  # s between reports
    rssi: int = _spec(required=False, default=200)  # local RSSI, SiK units 0..254
    remrssi: int = _spec(required=False, default=200)  # remote RSSI, SiK units 0..254
    noise: int = _spec(required=False, default=40)  # local noise, SiK units 0..254
    remnoise: int = _spec(required=False, default=40)  # remote noise, SiK units 0..254
    sysid: int = _spec(required=False, default=51)  # SiK's RADIO_SOURCE_SYSTEM '3'
    compid: int = _spec(required=False, default=68)  # SiK's RADIO_SOURCE_COMPONENT 'D'


@dataclass(frozen=True, slots=True)
class LinkProfile:
    name: str
    link: LinkSection
    uplink: DirectionProfile  # companion -> autopilot
    downlink: DirectionProfile  # autopilot -> companion
    radio_status: RadioStatusConfig
    source: str = "<memory>"


_PROBABILITIES = ("loss", "burst_p_enter", "burst_p_exit", "burst_loss_good", "burst_loss_bad")
_BYTE_FIELDS = ("rssi", "remrssi", "noise", "remnoise")


def profile_from_dict(data: dict[str, object], name: str, source: str = "<memory>") -> LinkProfile:
    """Build and validate a profile from a parsed TOML document."""
    known = ("link", "uplink", "downlink", "radio_status")
    for key in data:
        if key not in known:
            raise ConfigError(f"{source}: unknown section '[{key}]' (known: {', '.join(known)})")
    for key in known[:3]:
        if key not in data:
            raise ConfigError(f"{source}: section '[{key}]' is missing")
    link = build_table(LinkSection, "link", data["link"], source)
    if link.air == "tdm" and link.duplex != "half":
        raise ConfigError(f"{source}: 'link.air' = \"tdm\" takes turns on one channel: "
                          f"it needs 'link.duplex' = \"half\"")
    if not 2 <= link.tdm_air_rate_kbit_s <= 250:
        raise ConfigError(f"{source}: 'link.tdm_air_rate_kbit_s' must be 2..250 (SiK's "
                          f"AIR_SPEED), got {link.tdm_air_rate_kbit_s}")
    if not 10 <= link.tdm_max_window_ms <= 131:
        raise ConfigError(f"{source}: 'link.tdm_max_window_ms' must be 10..131 (SiK's "
                          f"MAX_WINDOW), got {link.tdm_max_window_ms}")
    if link.air == "tdm" and (link.serial_bytes_s or link.capacity_bytes_s) <= 0:
        raise ConfigError(f"{source}: 'link.air' = \"tdm\" needs a UART rate: "
                          f"'link.serial_bytes_s' or 'link.capacity_bytes_s' > 0")
    dirs = {}
    for key in ("uplink", "downlink"):
        d = build_table(DirectionProfile, key, data[key], source)
        if d.queue_bytes < 0:
            raise ConfigError(f"{source}: '{key}.queue_bytes' must be >= 0, got {d.queue_bytes}")
        for p in _PROBABILITIES:
            if getattr(d, p) > 1.0:
                raise ConfigError(f"{source}: '{key}.{p}' is a probability, got {getattr(d, p)}")
        if d.burst_p_enter > 0.0 and d.burst_p_exit == 0.0:
            raise ConfigError(f"{source}: '{key}.burst_p_exit' = 0 never leaves a burst")
        dirs[key] = d
    rs = build_table(RadioStatusConfig, "radio_status", data.get("radio_status", {}), source)
    for key in _BYTE_FIELDS:
        if not 0 <= getattr(rs, key) <= 255:
            raise ConfigError(f"{source}: 'radio_status.{key}' must be 0..255")
    for key in ("sysid", "compid"):
        if not 0 < getattr(rs, key) < 256:
            raise ConfigError(f"{source}: 'radio_status.{key}' must be 1..255")
    return LinkProfile(name, link, dirs["uplink"], dirs["downlink"], rs, source)


def resolve_profile_path(name_or_path: str) -> Path:
    """``wifi`` -> configs/links/wifi.toml; a path (with a / or ending in .toml) as it is."""
    if "/" in name_or_path or name_or_path.endswith(".toml"):
        return Path(name_or_path)
    path = PROFILE_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        raise ConfigError(f"no link profile {name_or_path!r} (known: {', '.join(profile_names())})")
    return path


def profile_names() -> list[str]:
    return sorted(p.stem for p in PROFILE_DIR.glob("*.toml"))


def load_profile(name_or_path: str) -> LinkProfile:
    """A profile by name (configs/links/NAME.toml) or path; ``ConfigError`` on any problem."""
    path = resolve_profile_path(name_or_path)
    return profile_from_dict(_read_toml(path), path.stem, str(path))
