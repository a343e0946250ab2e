"""Configuration: TOML files into frozen, validated dataclasses.

Every section of a config file maps to one dataclass below (the flight's own ``[flight]``,
``[predictor]``, ``[safety]``, ``[link]``: companion/config_flight.py); every key to one field.
Loading refuses unknown keys, missing keys, values of the wrong type or out of range, and a
non-Hurwitz observer polynomial, with a message naming the key and the file.  Nothing here is
mutable or global: the loaded ``Config`` is passed to whoever needs it.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from companion.config_flight import FlightConfig, LinkConfig, PredictorConfig, SafetyConfig
from companion.config_spec import ConfigError, Vec3, _spec

__all__ = ["Config", "ConfigError", "FlightConfig", "LinkConfig", "PredictorConfig",
           "SafetyConfig", "Vec3", "_spec", "build_table", "config_from_dict", "load_config",
           "replace_section"]


@dataclass(frozen=True, slots=True)
class VehicleModel:
    """What the controller knows of the vehicle."""

    nominal_mass_kg: float = _spec(positive=True)  # m_o
    gravity_m_s2: float = _spec(positive=True)  # g
    # Normalized-thrust model for MAVLink: thrust_norm = T / thrust_max_n (0 = not flying MAVLink).
    # The autopilot's rate loop as a first-order lag the companion compensates with a lead on
    # the rates it sends, s (0 = none: the paper applies rates instantly); and the cutoff of the
    # derivative that lead uses, Hz.
    rate_loop_tau_s: float = _spec(nonneg=True)
    rate_lead_filter_hz: float = _spec(positive=True)
    thrust_max_n: float = _spec(nonneg=True, required=False, default=0.0)
    # Identified by `companion identify` (or 0 = unknown / none): the loop delay from the state
    # sample a setpoint is computed on to the start of its effect in the telemetry, s; the lag
    # of the thrust response, s; the normalized thrust that holds altitude.
    rate_delay_s: float = _spec(nonneg=True, required=False, default=0.0)
    thrust_tau_s: float = _spec(nonneg=True, required=False, default=0.0)
    hover_thrust_norm: float = _spec(nonneg=True, required=False, default=0.0)
    # the lead on the sent rates is rate_lead_scale x rate_loop_tau_s (1: invert the lag; 0: off)
    rate_lead_scale: float = _spec(nonneg=True, required=False, default=1.0)
    # low-pass on Omega_hat (37) ahead of the trigger (36) and the sent rates, Hz (0: off, the paper)
    rate_command_filter_hz: float = _spec(nonneg=True, required=False, default=0.0)
    # the autopilot's velocity made consistent with its position below 1 / this, s (0: as sent;
    # companion/flight/velocity.py: PX4's EKF2 lets them disagree by 0.1-0.3 m/s)
    velocity_bias_tau_s: float = _spec(nonneg=True, required=False, default=0.0)


@dataclass(frozen=True, slots=True)
class ObserverConfig:
    """High-gain observer (20) on the reference position."""

    epsilon_s: float = _spec(positive=True)  # epsilon
    lambda1: float = _spec()  # lambda_1: s^2 + lambda_1 s + 1 must be Hurwitz
    pi1_0_m: Vec3 = _spec(length=3)  # pi_1(0)
    pi2_0_m: Vec3 = _spec(length=3)  # pi_2(0) = epsilon * p_d_dot(0) estimate (m)


@dataclass(frozen=True, slots=True)
class GainsConfig:
    """Controller gains of Tables I and II (diagonal matrices as 3-vectors)."""

    k1_1_s: Vec3 = _spec(length=3, positive=True)  # K_1
    k2_kg_s: Vec3 = _spec(length=3, positive=True)  # K_2
    zeta_p_s: Vec3 = _spec(length=3, positive=True)  # zeta_p, filter (17)
    zeta_v_s: Vec3 = _spec(length=3, positive=True)  # zeta_v, filter (31)
    w_r: float = _spec(positive=True)  # w_r, body-rate law (37)
    k_r: float = _spec(positive=True)  # k_r, body-rate law (37)
    k_eta_kg_s: Vec3 = _spec(length=3, positive=True)  # K_eta, disturbance observer (27)-(28)
    k_yaw_1_s: float = _spec(nonneg=True)  # proportional yaw law for Omega_hat_3
    yaw_ref_rad: float = _spec()  # desired yaw
    # alpha_dot of (17)-(19): "filter" (the paper's DSC filter) or "measured" (from the measured
    # velocity: -K_1 (v - p_d_dot) + p_d_ddot; far less noise on an estimated state)
    alpha_dot: str = _spec(choices=("filter", "measured"), required=False, default="filter")


@dataclass(frozen=True, slots=True)
class FuzzyConfig:
    """Fuzzy logic system (10)-(13) and adaptive law (34)."""

    centers: tuple[float, ...] = _spec()  # c_k: rule k uses centre c_k on every input of Z
    width_sq: float = _spec(positive=True)  # xi^2: membership exp(-(z - c)^2 / xi^2)
    gamma: float = _spec(positive=True)  # Gamma = gamma * I
    sigma: float = _spec(positive=True)  # sigma of (34)
    law: str = _spec(choices=("printed", "lyapunov"))  # sign of the e_v term, docs/interpretations.md 6


@dataclass(frozen=True, slots=True)
class TriggerConfig:
    """Event-trigger rule (36) plus what a MAVLink link needs."""

    theta: Vec3 = _spec(length=3, nonneg=True)  # vartheta_1..3
    y: float = _spec(positive=True)  # y
    max_silence_s: float = _spec(positive=True)  # keep-alive bound (< PX4 COM_OF_LOSS_T)
    thrust_deviation_n: float = _spec(nonneg=True)  # 0 = off; else send when |T - T_held| >= it
    transmit: str = _spec(choices=("event", "periodic"))
    periodic_hz: float = _spec(positive=True)  # used when transmit = "periodic"
    thrust: str = _spec(choices=("hold", "continuous"))  # ZOH thrust, or paper's continuous


@dataclass(frozen=True, slots=True)
class LimitsConfig:
    """Saturations of a real vehicle; 0 means off (the paper configs)."""

    thrust_max_n: float = _spec(nonneg=True)
    rate_max_rad_s: float = _spec(nonneg=True)
    # bounds on the desired force (33): r3d within this of vertical (0 = off), deg; and at least
    # this fraction of m_o g of it upwards (0 = off)
    tilt_max_deg: float = _spec(nonneg=True, required=False, default=0.0)
    min_lift_frac: float = _spec(nonneg=True, required=False, default=0.0)


@dataclass(frozen=True, slots=True)
class ReferenceConfig:
    """Reference trajectory (40): [sin wt, cos wt, z0 + a sin wt] (+ offset)."""

    kind: str = _spec(choices=("paper40",))
    z_sign: float = _spec()  # +1: z = 2 + 0.5 sin t as printed; -1: altitude (NED z up is negative)
    offset_ned_m: Vec3 = _spec(length=3)


@dataclass(frozen=True, slots=True)
class ConditioningConfig:
    """Reference conditioning between position reports and the controller (core/conditioning)."""

    kind: str = _spec(choices=("none", "kalman"))  # none: raw samples held (the paper's observer)
    velocity_source: str = _spec(choices=("observer", "conditioner"))  # p_d_dot from (20) or KF
    model_order: int = _spec(choices=(2, 3, 4, 5))  # Kalman states per axis: 2 CV ... 5 const. snap
    noise_m: float = _spec(positive=True)  # report noise std assumed by the Kalman filter, m
    process_psd: float = _spec(positive=True)  # PSD of the white highest derivative, SI
    smoother_hz: float = _spec(positive=True)  # natural frequency of the smoother, Hz
    max_accel_m_s2: float = _spec(positive=True)  # smoother acceleration bound, m/s^2
    max_error_m: float = _spec(positive=True)  # position error the smoother closes at once, m
    timeout_s: float = _spec(positive=True)  # reports older than this: hold the reference, s
    hold_decay_s: float = _spec(positive=True)  # velocity decay time constant in a gap, s


@dataclass(frozen=True, slots=True)
class SimulationConfig:
    """In-process simulation: control rate, horizon, initial conditions."""

    dt_s: float = _spec(positive=True)
    duration_s: float = _spec(positive=True)
    p0_ned_m: Vec3 = _spec(length=3)
    v0_ned_m_s: Vec3 = _spec(length=3)
    settle_s: float = _spec(nonneg=True)  # metrics are taken over t >= settle_s


@dataclass(frozen=True, slots=True)
class PlantConfig:
    """The simulated vehicle's truth (unknown to the controller)."""

    mass_kg: float = _spec(positive=True)
    gravity_m_s2: float = _spec(positive=True)
    disturbance: bool = _spec()
    disturbance_tau_s: Vec3 = _spec(length=3, positive=True)
    disturbance_gain_m_s2: Vec3 = _spec(length=3, nonneg=True)
    noise_sample_s: float = _spec(positive=True)
    # the vehicle's rate loop, as the mock models it: first-order lag on the commanded body
    # rates, s (0 = ideal, the paper); with the limits of [limits] applied to the command
    rate_tau_s: float = _spec(nonneg=True)
    # the simulated vehicle's thrust lag (motors), s, and its loop delay beyond the uplink's, s
    thrust_tau_s: float = _spec(nonneg=True, required=False, default=0.0)
    drag_n_per_m_s: float = _spec(nonneg=True, required=False, default=0.0)  # linear drag, N/(m/s)


@dataclass(frozen=True, slots=True)
class Config:
    """A whole configuration file."""

    vehicle: VehicleModel
    observer: ObserverConfig
    gains: GainsConfig
    fuzzy: FuzzyConfig
    trigger: TriggerConfig
    limits: LimitsConfig
    reference: ReferenceConfig
    conditioning: ConditioningConfig
    simulation: SimulationConfig
    plant: PlantConfig
    flight: FlightConfig
    predictor: PredictorConfig = field(default_factory=PredictorConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    link: LinkConfig = field(default_factory=LinkConfig)
    source: str = "<memory>"


_SECTION_TYPES = {
    "vehicle": VehicleModel, "observer": ObserverConfig, "gains": GainsConfig,
    "fuzzy": FuzzyConfig, "trigger": TriggerConfig, "limits": LimitsConfig,
    "reference": ReferenceConfig, "conditioning": ConditioningConfig,
    "simulation": SimulationConfig, "plant": PlantConfig, "flight": FlightConfig,
    "predictor": PredictorConfig, "safety": SafetyConfig, "link": LinkConfig,
}
# sections a file may leave out: every key has a default
_OPTIONAL_SECTIONS = frozenset({"predictor", "safety", "link"})


def _convert(value: Any, f: Any, where: str) -> Any:
    meta = f.metadata
    tname = str(f.type)
    if tname == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if tname == "int":
        if not isinstance(value, int) or isinstance(value, bool):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        if meta["choices"] and value not in meta["choices"]:
            raise ConfigError(f"{where}: must be one of {meta['choices']}; got {value!r}")
        return value
    if tname == "str":
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        if meta["choices"] and value not in meta["choices"]:
            raise ConfigError(f"{where}: must be one of {', '.join(meta['choices'])}; got {value!r}")
        return value
    if tname.startswith(("Vec3", "tuple")):
        if not isinstance(value, list) or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in value
        ):
            raise ConfigError(f"{where}: expected a list of numbers, got {value!r}")
        n = meta["length"]
        if n is not None and len(value) != n:
            raise ConfigError(f"{where}: expected {n} numbers, got {len(value)}")
        if not value:
            raise ConfigError(f"{where}: expected at least one number")
        items = [float(x) for x in value]
        for x in items:
            _check_number(x, meta, where)
        return tuple(items)
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise ConfigError(f"{where}: expected a number, got {value!r}")
    x = float(value)
    _check_number(x, meta, where)
    return x


def _check_number(x: float, meta: Any, where: str) -> None:
    if not math.isfinite(x):
        raise ConfigError(f"{where}: must be finite, got {x}")
    if meta["positive"] and not x > 0.0:
        raise ConfigError(f"{where}: must be > 0, got {x}")
    if meta["nonneg"] and x < 0.0:
        raise ConfigError(f"{where}: must be >= 0, got {x}")


def _build_section(name: str, table: Any, source: str) -> Any:
    return build_table(_SECTION_TYPES[name], name, table, source)


def build_table(cls: Any, name: str, table: Any, source: str) -> Any:
    """One TOML table into the frozen dataclass ``cls`` whose fields are made with ``_spec``:
    unknown and missing keys, wrong types and out-of-range values refused, naming ``[name]``
    and ``source``.  Public so that other TOML files (link profiles) get the same checks."""
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: [{name}] must be a table")
    known = {f.name: f for f in fields(cls)}
    for key in table:
        if key not in known:
            raise ConfigError(f"{source}: unknown key '{name}.{key}' (known: {', '.join(known)})")
    values = {}
    for key, f in known.items():
        where = f"{source}: '{name}.{key}'"
        if key not in table:
            if f.metadata["required"]:
                raise ConfigError(f"{where} is missing")
            continue
        values[key] = _convert(table[key], f, where)
    return cls(**values)


def config_from_dict(data: dict[str, Any], source: str = "<memory>") -> Config:
    """Build and validate a ``Config`` from a parsed TOML document."""
    for key in data:
        if key not in _SECTION_TYPES:
            raise ConfigError(
                f"{source}: unknown section '[{key}]' (known: {', '.join(_SECTION_TYPES)})"
            )
    sections = {}
    for name in _SECTION_TYPES:
        if name not in data:
            if name in _OPTIONAL_SECTIONS:
                sections[name] = _build_section(name, {}, source)
                continue
            raise ConfigError(f"{source}: section '[{name}]' is missing")
        sections[name] = _build_section(name, data[name], source)
    cfg = Config(**sections, source=source)
    _check_cross(cfg)
    return cfg


def _check_cross(cfg: Config) -> None:
    src = cfg.source
    # s^2 + lambda_1 s + 1 is Hurwitz iff lambda_1 > 0 (Lemma 1 with n = 2).
    if not cfg.observer.lambda1 > 0.0:
        raise ConfigError(
            f"{src}: 'observer.lambda1' = {cfg.observer.lambda1} makes s^2 + lambda1 s + 1 "
            "non-Hurwitz (needs lambda1 > 0)"
        )
    if cfg.trigger.max_silence_s >= 1.0:
        raise ConfigError(
            f"{src}: 'trigger.max_silence_s' = {cfg.trigger.max_silence_s} s must be below PX4's "
            "COM_OF_LOSS_T (1 s) or the autopilot leaves OFFBOARD"
        )
    if cfg.flight.dt_min_s >= cfg.flight.dt_max_s:
        raise ConfigError(f"{src}: 'flight.dt_min_s' must be below 'flight.dt_max_s'")
    bridged = cfg.predictor.kind != "none" and cfg.predictor.bridge_hz > 0.0
    step_hz, step_key = (cfg.predictor.bridge_hz, "predictor.bridge_hz") if bridged else \
        (cfg.flight.state_stream_hz, "flight.state_stream_hz")  # the control step's rate
    if not 1.0 / cfg.flight.dt_max_s <= step_hz <= 1.0 / cfg.flight.dt_min_s:
        raise ConfigError(
            f"{src}: '{step_key}' must lie in [1 / dt_max_s, 1 / dt_min_s], got {step_hz:g} Hz"
            + ("" if bridged else " (slower state needs [predictor] kind = \"smith\" and "
               "bridge_hz)"))
    if cfg.predictor.bridge_hz > 0.0 and cfg.predictor.kind == "none":
        raise ConfigError(f"{src}: 'predictor.bridge_hz' needs 'predictor.kind' = \"smith\"")
    if cfg.predictor.link_delay == "uplink" and not bridged:  # "now" comes from the ticks
        raise ConfigError(f"{src}: 'predictor.link_delay' = \"uplink\" runs on the TIMESYNC "
                          "clock between samples: it needs 'predictor.bridge_hz' > 0")
    if not 0 < cfg.flight.target_sysid < 256:
        raise ConfigError(f"{src}: 'flight.target_sysid' must be a MAVLink system id 1..255")
    if cfg.link.max_share > 1.0 or not 0 <= cfg.link.resend_attempts <= 10:
        raise ConfigError(f"{src}: 'link.max_share' must be in (0, 1] and 'link.resend_attempts' "
                          "in 0..10")
    if cfg.reference.z_sign not in (1.0, -1.0):
        raise ConfigError(f"{src}: 'reference.z_sign' must be 1 or -1, got {cfg.reference.z_sign}")


def _read_toml(path: Path, chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """The TOML table of ``path``, with ``extends = "other.toml"`` resolved.

    A file that extends another (path relative to the file) states only what differs: its
    sections' keys replace the base's, key by key; bases may extend further bases.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config ({exc.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    base_name = data.pop("extends", None)
    if base_name is None:
        return data
    if not isinstance(base_name, str):
        raise ConfigError(f"{path}: 'extends' must be a file name (a string)")
    base_path = (path.parent / base_name).resolve()
    if base_path in chain or base_path == path.resolve():
        raise ConfigError(f"{path}: 'extends' makes a cycle through {base_path}")
    merged = _read_toml(base_path, chain + (path.resolve(),))
    for section, table in data.items():
        if isinstance(table, dict) and isinstance(merged.get(section), dict):
            merged[section] = {**merged[section], **table}
        else:
            merged[section] = table
    return merged


def load_config(path: str | Path) -> Config:
    """Load a TOML config file, or a shipped config by name (``px4_sitl``, see
    companion/config_files.py); raises ``ConfigError`` naming the file and key on any problem."""
    from companion.config_files import resolve_config  # it imports ConfigError from here

    path = resolve_config(path)
    return config_from_dict(_read_toml(path), source=str(path))


def replace_section(cfg: Config, section: str, **changes: Any) -> Config:
    """A copy of ``cfg`` with some fields of one section changed (used by CLI overrides)."""
    from dataclasses import replace

    return replace(cfg, **{section: replace(getattr(cfg, section), **changes)})
