"""Ground-truth record: what only the mock knows, for replay beside the companion's flight log.

Format: JSON Lines (UTF-8, one JSON object per line), schema ``sitl_mock.truth/1``.

* Line 1, ``{"kind": "header", ...}``: ``schema``, ``mass_kg`` (true mass), ``gravity_m_s2``,
  ``thrust_max_n`` (newtons at normalized thrust 1), ``home`` (lat_deg, lon_deg, alt_amsl_m: the
  origin of the NED flight frame), ``plant_seed``, ``disturbance`` (bool), ``physics_dt_s``,
  ``rate_hz`` and ``config`` (the whole configuration as loaded).
* Then ``{"kind": "state", ...}`` at ``truth.rate_hz`` of simulated time: ``t_s`` (simulated
  seconds since boot), ``time_boot_ms`` (the same clock the telemetry carries), ``p_ned_m``,
  ``v_ned_m_s``, ``q_wxyz`` (body FRD -> NED), ``omega_frd_rad_s`` (rates reached),
  ``d_ned_m_s2`` (true disturbance (41), an acceleration), ``thrust_n`` (applied, after the
  motors' lag), ``thrust_norm_cmd``, ``omega_cmd_frd_rad_s`` (what the autopilot commanded),
  ``rate_cmd_frd_rad_s`` (the command in effect after ``vehicle.rate_delay_s``), ``mass_kg``,
  ``mode``, ``armed``, ``on_ground`` and, when the target is on, ``target_p_ned_m`` (reference
  (40) without noise).
* Last, ``{"kind": "end", "t_s": ..., "counters": {...}}`` when the mock stops cleanly.

Load with ``[json.loads(line) for line in open(path)]``.
"""

from __future__ import annotations

import dataclasses
import json
from typing import IO, Any

from sitl_mock.config import MockConfig
from sitl_mock.target import reference_ned_m

SCHEMA = "sitl_mock.truth/1"


class TruthWriter:
    """Writes the records to an already opened text file (the edge opens and closes it)."""

    def __init__(self, fh: IO[str], cfg: MockConfig, target_on: bool) -> None:
        self.fh = fh
        self.target_on = target_on
        header = {
            "kind": "header", "schema": SCHEMA, "mass_kg": cfg.plant.mass_kg,
            "gravity_m_s2": cfg.plant.gravity_m_s2, "thrust_max_n": cfg.vehicle.thrust_max_n,
            "home": dataclasses.asdict(cfg.home), "plant_seed": cfg.plant.seed,
            "disturbance": cfg.plant.disturbance, "physics_dt_s": cfg.plant.physics_dt_s,
            "rate_hz": cfg.truth.rate_hz, "config": dataclasses.asdict(cfg),
        }
        self._write(header)

    def _write(self, record: dict[str, Any]) -> None:
        self.fh.write(json.dumps(record, separators=(",", ":")) + "\n")

    def write_states(self, records: list[dict[str, Any]]) -> None:
        for rec in records:
            if self.target_on:
                rec["target_p_ned_m"] = list(reference_ned_m(rec["t_s"]))
            self._write(rec)

    def close(self, t_s: float, counters: dict[str, int]) -> None:
        self._write({"kind": "end", "t_s": round(t_s, 6), "counters": counters})
        self.fh.flush()
