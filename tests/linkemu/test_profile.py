"""Link profiles: the shipped ones load; a bad one is refused with the file and key named."""

from __future__ import annotations

from pathlib import Path

import pytest

from companion.config import ConfigError
from companion.linkemu.profile import load_profile, profile_names

REQUIRED = {"wifi", "sik57600", "sik57600_lossy", "lte", "delay100"}

GOOD = """
[link]
capacity_bytes_s = 1000  # B/s
duplex = "half"
[uplink]
queue_bytes = 500  # B
latency_ms = 10.0  # ms
jitter_ms = 5.0  # ms
loss = 0.01
[downlink]
queue_bytes = 500  # B
latency_ms = 10.0  # ms
jitter_ms = 5.0  # ms
loss = 0.01
"""


def test_the_issue_profiles_are_shipped_and_load() -> None:
    assert REQUIRED <= set(profile_names())
    for name in profile_names():
        p = load_profile(name)
        assert p.name == name and p.link.duplex in ("full", "half")


def test_sik_profiles_are_half_duplex_radios_and_lossy_extends_sik() -> None:
    sik, lossy = load_profile("sik57600"), load_profile("sik57600_lossy")
    assert sik.link.duplex == "half" and sik.link.capacity_bytes_s == 5760.0
    assert sik.radio_status.enabled and lossy.radio_status.enabled
    assert lossy.link.capacity_bytes_s == sik.link.capacity_bytes_s  # inherited
    assert lossy.downlink.burst_p_enter > 0 and lossy.downlink.loss > sik.downlink.loss


def test_every_value_of_every_shipped_profile_has_a_comment() -> None:
    for name in profile_names():
        text = (Path("configs/links") / f"{name}.toml").read_text(encoding="utf-8")
        lines = text.splitlines()
        for i, line in enumerate(lines):
            code = line.split("#")[0].strip()
            if "=" in code and not code.startswith(("extends", "description")):
                above = lines[i - 1].strip() if i else ""
                assert "#" in line or above.startswith("#"), f"{name}.toml:{i + 1}: {line}"


@pytest.mark.parametrize("edit, message", [
    (("loss = 0.01\n[downlink]", "loss = 0.01\nspeed = 3\n[downlink]"), "unknown key 'uplink.speed'"),
    (('duplex = "half"', 'duplex = "simplex"'), "link.duplex"),
    (("loss = 0.01\n[downlink]", "loss = 1.5\n[downlink]"), "'uplink.loss' is a probability"),
    (("queue_bytes = 500", "queue_bytes = -1"), "queue_bytes' must be >= 0"),
    (("latency_ms = 10.0", "latency_ms = -1.0"), "latency_ms"),
    (("[link]", "[radio]\n[link]"), "unknown section '[radio]'"),
    (("capacity_bytes_s = 1000  # B/s\n", ""), "'link.capacity_bytes_s' is missing"),
])
def test_a_bad_profile_is_refused_naming_the_key(tmp_path: Path, edit: tuple[str, str],
                                                 message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(GOOD.replace(edit[0], edit[1], 1), encoding="utf-8")
    with pytest.raises(ConfigError, match=None) as info:
        load_profile(str(path))
    assert message in str(info.value) and "bad.toml" in str(info.value)


def test_the_good_template_loads(tmp_path: Path) -> None:
    path = tmp_path / "good.toml"
    path.write_text(GOOD, encoding="utf-8")
    p = load_profile(str(path))
    assert p.uplink.latency_s == 0.01 and not p.radio_status.enabled


def test_an_unknown_name_lists_the_known_ones() -> None:
    with pytest.raises(ConfigError, match="known: .*sik57600"):
        load_profile("nope")
