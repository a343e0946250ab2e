"""The vehicle profile: a TOML file of identified values that a flight config ``extends``.

It holds only keys of the existing config sections (companion/config.py refuses others), each
with its unit and the flight it comes from; the per-axis fits are comments.  A flight config
uses it with ``extends = "PROFILE.toml"`` and leaves those keys out (a key the config states
itself wins over the profile's).  The header says which command wrote it.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

KEYS_NEEDED = ("rate_delay_s", "rate_tau_s", "hover_thrust_norm", "thrust_scale_n")


def missing(result: dict[str, Any]) -> list[str]:
    """The profile's values the result lacks (a profile is written only when none is)."""
    return [k for k in KEYS_NEEDED if result.get(k) is None]


def _f(x: float, digits: int = 4) -> str:
    return f"{x:.{digits}g}"


def profile_text(result: dict[str, Any], command: str, flight: str, base: str | None,
                 name: str = "profile.toml") -> str:
    """The profile TOML for an :func:`~companion.identify.analyze.analyze` result.

    ``command``: the command line that made it; ``flight``: the tlog; ``base``: the config the
    thrust scale is for (its nominal mass), or None; ``name``: the profile's file name.
    """
    gaps = missing(result)
    if gaps:
        raise ValueError(f"not identified: {', '.join(gaps)}; no profile written")
    src = f"flight {Path(flight).name}"
    axes = result["axes"]
    th = result["thrust"]
    m_o = result["nominal_mass_kg"]
    lines = [
        "# Vehicle profile identified by `companion identify` (companion/identify/); generated,",
        "# not hand-written. Regenerate with the command below rather than editing it.",
        f"# Command: {command}",
        f"# Flight: {flight} (fitted {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; "
        f"{result['in_effect_s']:.1f} s with our setpoints in effect in the air, telemetry "
        f"{result['clock']['rate_source']})",
        f"# Use: `extends = \"{name}\"` in a flight config, leaving these keys out (the "
        "config's own keys win).",
        "# Delay D: from the autopilot time of the newest state sample when a setpoint was sent "
        "to the",
        "# start of its effect in the telemetry's own time stamps; lag tau: first-order lag after "
        "D.",
        "# Model per axis: measured = gain * lag_tau(command)(t - D) + offset (fit quality over "
        "the samples fitted):",
        "#   axis     D ms   tau ms   gain    R^2     NRMSE  samples  command std",
    ]
    for name in ("roll", "pitch", "yaw"):
        a = axes.get(name)
        if a is None:
            lines.append(f"#   {name:<6}  not identified: {result['errors'].get(name, '?')}")
            continue
        lines.append(f"#   {name:<6} {a['delay_s'] * 1e3:6.1f} {a['tau_s'] * 1e3:7.1f} "
                     f"{a['gain']:7.3f} {a['r2']:7.4f} {a['nrmse']:7.4f} {a['n_samples']:7d}  "
                     f"{a['input_std']:.3g} rad/s" + ("  (at a search bound)" if a["at_bound"] else ""))
    lines.append(f"#   thrust {th['delay_s'] * 1e3:6.1f} {th['tau_s'] * 1e3:7.1f} "
                 f"{th['gain']:7.3f} {th['r2']:7.4f} {th['nrmse']:7.4f} {th['n_samples']:7d}  "
                 f"{th['input_std']:.3g} (normalized); gain in m/s^2 per unit thrust x cos(tilt),"
                 f" offset {th['offset']:.3f} m/s^2")
    used = "/".join(result["rate_axes_used"])
    per = ", ".join(f"{n} {axes[n]['delay_s'] * 1e3:.1f}" for n in ("roll", "pitch", "yaw")
                    if n in axes)
    per_tau = ", ".join(f"{n} {axes[n]['tau_s'] * 1e3:.1f}" for n in ("roll", "pitch", "yaw")
                        if n in axes)
    hover = result["hover_thrust_norm"]
    scale = result["thrust_scale_n"]
    base_txt = f" of {base}" if base else ""
    lines += [
        "",
        "[vehicle]",
        f"rate_delay_s = {_f(result['rate_delay_s'])}  # s, body-rate loop delay D, weighted "
        f"mean of {used} ({per} ms), {src}",
        f"rate_loop_tau_s = {_f(result['rate_tau_s'])}  # s, body-rate first-order lag after D, "
        f"weighted mean of {used} ({per_tau} ms), {src}",
        f"hover_thrust_norm = {_f(hover)}  # normalized thrust that holds altitude level "
        f"(-offset / gain of the thrust fit), {src}",
        f"thrust_max_n = {_f(scale)}  # N at normalized thrust 1 for nominal_mass_kg = {m_o:g} kg"
        f"{base_txt}: m_o g / hover_thrust_norm, {src}",
    ]
    if result.get("thrust_lag_identified"):
        lines.append(f"thrust_tau_s = {_f(result['thrust_tau_s'])}  # s, lag of the vertical "
                     f"acceleration after its delay of {result['thrust_delay_s'] * 1e3:.1f} ms, "
                     f"{src}")
    else:
        lines.append(f"# thrust_tau_s: not identified reliably in this flight (thrust fit R^2 "
                     f"{th['r2']:.2f}, lag {th['tau_s'] * 1e3:.0f} ms, delay "
                     f"{th['delay_s'] * 1e3:.0f} ms); left to the flight config")
    lines += [
        "",
        "[limits]",
        f"thrust_max_n = {_f(scale)}  # N, thrust saturation = normalized thrust 1 "
        f"(vehicle.thrust_max_n), {src}",
        "",
    ]
    return "\n".join(lines)


def write_profile(path: Path, text: str) -> None:
    """Write the profile (creating its directory); OSError propagates."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
