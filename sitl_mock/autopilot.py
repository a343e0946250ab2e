"""Sans-I/O PX4 stand-in: modes, arming, commands, offboard and its failsafe, the flying itself.

Like h11's ``Connection`` it does no I/O and reads no clock: the driver feeds it datagrams with
:meth:`Autopilot.receive` and simulated time with :meth:`Autopilot.advance`, and collects
``(link, datagram)`` pairs from :meth:`Autopilot.data_to_send`.  Every timeout (COM_OF_LOSS_T,
COM_DISARM_LAND, COM_DISARM_PRFLT) is counted in simulated seconds, so the same behaviour holds
in real time, at ``--speed N`` and in a unit test that advances time by hand.

Links: index 0 is the onboard (offboard API) link, 1 the GCS link; each has its own sequence
numbers, stream rates and bad-frame counters.  Replies go out on the link the request came in on.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock import cascade, commands, modes, params, telemetry
from sitl_mock.codec import Counters, Decoder, Encoder
from sitl_mock.config import MockConfig, rates_hz
from sitl_mock.dynamics import PlantParams, Vec3, acceleration
from sitl_mock.estimate import Estimate, EstimateModel
from sitl_mock.modes import FAILSAFE_MODE, AutoTask, Mode, start_task
from sitl_mock.offboard import OffboardInput
from sitl_mock.vehicle import VehicleState, initial_vehicle_state
from sitl_mock.vehicle import step as vehicle_step

ONBOARD, GCS = 0, 1
ESTIMATE_STREAMS = ("attitude", "attitude_quaternion", "local_position_ned", "global_position_int")
LANDED_ON_GROUND = mavlink.MAV_LANDED_STATE_ON_GROUND
LANDED_IN_AIR = mavlink.MAV_LANDED_STATE_IN_AIR
LANDED_TAKEOFF = mavlink.MAV_LANDED_STATE_TAKEOFF
LANDED_LANDING = mavlink.MAV_LANDED_STATE_LANDING


class Link:
    """Per-link protocol state: encoder (owns seq), decoder (counts bad frames), streams."""

    def __init__(self, rates: dict[str, float], t0_s: float, data_rate_bytes_s: float = 0.0) -> None:
        self.encoder = Encoder(1, 1)
        self.decoder = Decoder()
        self.scheduler = telemetry.Scheduler.from_rates(rates, t0_s, data_rate_bytes_s)
        self.echoed_t_s = -math.inf  # arrival time of the rate setpoint last echoed, s

    @property
    def counters(self) -> Counters:
        return self.decoder.counters


class Autopilot:
    """The mock PX4 (system 1, component 1). Mutable; all times are simulated seconds."""

    def __init__(self, cfg: MockConfig, t0_s: float = 0.0) -> None:
        self.cfg = cfg
        self.plant_params = PlantParams(
            mass_kg=cfg.plant.mass_kg, gravity_m_s2=cfg.plant.gravity_m_s2,
            disturbance=cfg.plant.disturbance, noise_sample_s=cfg.plant.noise_sample_s,
            drag_n_per_m_s=cfg.vehicle.drag_n_per_m_s,
        )
        self.rng = np.random.default_rng(cfg.plant.seed)
        self.estimator = EstimateModel(cfg.estimate, np.random.default_rng(cfg.estimate.seed))
        self.t_s = t0_s
        self.vehicle: VehicleState = initial_vehicle_state(t0_s)
        self.armed = False
        self.mode = Mode.HOLD
        self.task: AutoTask = start_task(Mode.HOLD, (0.0, 0.0, 0.0), 0.0, 0.0, 0.0)
        self.params = params.initial_values(cfg.autopilot)
        self.links = [Link(rates_hz(cfg.telemetry.onboard), t0_s,
                           cfg.link.onboard_data_rate_bytes_s),
                      Link(rates_hz(cfg.telemetry.gcs), t0_s)]
        self.offboard = OffboardInput()
        self.ctrl_mem = cascade.Memory()
        self.thrust_norm_cmd = 0.0
        self.omega_cmd: Vec3 = (0.0, 0.0, 0.0)
        self._next_control_s = t0_s
        self._next_truth_s = t0_s
        self._armed_at_s = -math.inf
        self._taken_off = False
        self._landed_since_s = -math.inf
        self.ignored_other_target = 0  # commands/setpoints addressed to another system
        self.events: list[str] = []  # human-readable log lines (mode changes, failsafes)
        self.clock_requests: list[float] = []  # SYSTEM_TIME from clients: lockstep targets, s
        self._outbox: list[tuple[int, bytes]] = []
        self._truth: list[dict[str, Any]] = []

    # ---------------------------------------------------------------- driver interface
    def receive(self, link: int, data: bytes) -> int:
        """Handle one datagram that arrived on ``link`` at the current simulated time.

        Returns the number of good MAVLink 2 frames it held (the driver only lets a sender
        with good frames redirect the link: garbage never does)."""
        msgs = self.links[link].decoder.decode_datagram(data)
        for msg in msgs:
            try:
                self._handle(link, msg)
            except Exception as exc:  # noqa: BLE001 - a message must never kill the vehicle
                self.links[link].counters.invalid += 1
                self.events.append(f"t={self.t_s:.3f} error handling {msg.get_type()}: {exc!r}")
        return len(msgs)

    def advance(self, t_s: float) -> None:
        """Run physics (fixed ``physics_dt_s``), control and telemetry up to simulated ``t_s``."""
        dt = self.cfg.plant.physics_dt_s
        while self.t_s + dt <= t_s + 1e-9:
            self._tick(dt)

    def data_to_send(self) -> list[tuple[int, bytes]]:
        out, self._outbox = self._outbox, []
        return out

    def truth_to_write(self) -> list[dict[str, Any]]:
        out, self._truth = self._truth, []
        return out

    def counters(self) -> dict[str, int]:
        total = Counters()
        for link in self.links:
            total.add(link.counters)
        d = total.as_dict()
        d["other_target"] = self.ignored_other_target
        return d

    # ---------------------------------------------------------------- state helpers
    @property
    def time_boot_ms(self) -> int:
        return int(self.t_s * 1000.0) & 0xFFFFFFFF

    @property
    def landed_state(self) -> int:
        if self.vehicle.on_ground:
            return LANDED_ON_GROUND
        if self.mode == Mode.TAKEOFF:
            return LANDED_TAKEOFF
        if self.mode == Mode.LAND or (self.mode == Mode.RTL and self.task.phase == "land"):
            return LANDED_LANDING
        return LANDED_IN_AIR

    def send(self, link: int | None, msg: Any) -> None:
        """Queue ``msg`` on one link, or on every link if ``link`` is None."""
        for k in (range(len(self.links)) if link is None else (link,)):
            self._outbox.append((k, self.links[k].encoder.encode(msg)))

    def heartbeat_msg(self) -> Any:
        main = self.mode.value[0]
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        if main == modes.MAIN_AUTO:
            base |= mavlink.MAV_MODE_FLAG_AUTO_ENABLED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        elif main == modes.MAIN_OFFBOARD:
            base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        else:
            base |= mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        status = mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
        return mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, base, self.mode.custom_mode,
            status, 3)

    def set_mode(self, mode: Mode, why: str) -> None:
        """Enter ``mode`` (no-op if already in it) and announce it in an immediate heartbeat."""
        if mode == self.mode:
            return
        p = self.vehicle.plant.p_ned_m
        yaw = telemetry.euler_rpy(self.vehicle.plant.r_body_to_ned)[2]
        self.task = start_task(mode, p, yaw, self.params["MIS_TAKEOFF_ALT"],
                               self.params["RTL_RETURN_ALT"])
        self.events.append(f"t={self.t_s:.3f} mode {self.mode.name} -> {mode.name} ({why})")
        self.mode = mode
        self.send(None, self.heartbeat_msg())

    def set_armed(self, armed: bool, why: str) -> None:
        if armed == self.armed:
            return
        self.armed = armed
        self.events.append(f"t={self.t_s:.3f} {'armed' if armed else 'disarmed'} ({why})")
        if armed:
            self._armed_at_s = self.t_s
            self._taken_off = False
            self._landed_since_s = -math.inf
            self.ctrl_mem = cascade.Memory()
        self.send(None, self.heartbeat_msg())

    def offboard_alive(self) -> bool:
        return self.t_s - self.offboard.last_t_s <= self.params["COM_OF_LOSS_T"]

    # ---------------------------------------------------------------- the loop
    def _tick(self, dt: float) -> None:
        if self.t_s >= self._next_control_s - 1e-9:
            self._control(self.cfg.cascade.control_dt_s)
            self._next_control_s += self.cfg.cascade.control_dt_s
        self.vehicle = vehicle_step(self.cfg.vehicle, self.plant_params, self.vehicle,
                                    self.thrust_norm_cmd, self.omega_cmd, dt, self.rng)
        self.t_s = self.vehicle.plant.t_s
        pl = self.vehicle.plant
        self.estimator.record(self.t_s, pl.p_ned_m, pl.v_ned_m_s, pl.r_body_to_ned,
                              self.vehicle.omega_frd_rad_s)
        for k, link in enumerate(self.links):
            for name in link.scheduler.due(self.t_s):
                msg = self._echo(link) if name == "attitude_target" else self.stream_msg(name)
                if msg is not None:
                    self.send(k, msg)
        if self.cfg.truth.rate_hz > 0.0 and self.t_s >= self._next_truth_s - 1e-9:
            self._truth.append(self.truth_record())
            self._next_truth_s += 1.0 / self.cfg.truth.rate_hz

    def _control(self, dt: float) -> None:
        """Mode logic, failsafes, auto-disarm, then the commands held until the next call."""
        if self.mode == Mode.OFFBOARD and not self.offboard_alive():
            act = int(self.params["COM_OBL_RC_ACT"])
            self.set_mode(FAILSAFE_MODE.get(act, Mode.HOLD), "offboard setpoints lost")
        v = self.vehicle
        p, vel, r = v.plant.p_ned_m, v.plant.v_ned_m_s, v.plant.r_body_to_ned
        if self.armed:
            self._auto_disarm()
        if not self.armed:
            self.thrust_norm_cmd, self.omega_cmd = 0.0, (0.0, 0.0, 0.0)
            self.ctrl_mem = cascade.Memory((0.0, 0.0, 0.0), vel)
            return
        if self.mode == Mode.OFFBOARD and self.offboard.kind in ("rates", "attitude"):
            self.thrust_norm_cmd = self.offboard.thrust_norm
            if self.offboard.kind == "rates":
                self.omega_cmd = self.offboard.omega_frd_rad_s
            else:
                self.omega_cmd = cascade.attitude_rates(self.cfg.cascade, r, self.offboard.r_sp)
            self.ctrl_mem = cascade.Memory(self.ctrl_mem.vel_int_ned, vel)
            return
        if v.on_ground and self.mode not in (Mode.TAKEOFF, Mode.OFFBOARD):
            # On the ground, armed, and no mode that climbs: motors idle, vehicle stays put.
            self.thrust_norm_cmd, self.omega_cmd = 0.0, (0.0, 0.0, 0.0)
            self.ctrl_mem = cascade.Memory((0.0, 0.0, 0.0), vel)
            return
        if self.mode == Mode.OFFBOARD:
            sp = self.offboard.setpoint if self.offboard.kind == "position" else cascade.Setpoint(
                p, yaw_rad=self.task.yaw_rad)
        else:
            sp, self.task = modes.auto_setpoint(self.task, p, self.params["MPC_LAND_SPEED"],
                                                self.params["MPC_TKO_SPEED"])
            if modes.takeoff_done(self.task, p):
                self.set_mode(Mode.HOLD, "takeoff complete")
        self.thrust_norm_cmd, self.omega_cmd, self.ctrl_mem = cascade.update(
            self.cfg.cascade, self.ctrl_mem, sp, p, vel, r, dt)

    def _auto_disarm(self) -> None:
        """COM_DISARM_LAND after a landing, COM_DISARM_PRFLT if it never took off."""
        if not self.vehicle.on_ground:
            self._taken_off = True
            self._landed_since_s = -math.inf
            return
        if self._taken_off:
            if self._landed_since_s == -math.inf:
                self._landed_since_s = self.t_s
            limit = self.params["COM_DISARM_LAND"]
            if limit >= 0.0 and self.t_s - self._landed_since_s >= limit:
                self.set_armed(False, "landed (COM_DISARM_LAND)")
        else:
            limit = self.params["COM_DISARM_PRFLT"]
            busy = self.mode == Mode.TAKEOFF
            if limit >= 0.0 and not busy and self.t_s - self._armed_at_s >= limit:
                self.set_armed(False, "no takeoff (COM_DISARM_PRFLT)")

    # ---------------------------------------------------------------- messages
    def estimate(self) -> Estimate:
        """The state as the telemetry reports it now (``sitl_mock.estimate``; exact by default)."""
        v = self.vehicle
        pl = v.plant
        return self.estimator.estimate(self.t_s, pl.p_ned_m, pl.v_ned_m_s, pl.r_body_to_ned,
                                       v.omega_frd_rad_s, v.on_ground)

    def stream_msg(self, name: str) -> Any:
        v = self.vehicle
        pl = v.plant
        t_ms = self.time_boot_ms
        home = self.cfg.home
        if name == "heartbeat":
            return self.heartbeat_msg()
        if name == "sys_status":
            return telemetry.sys_status()
        if name == "extended_sys_state":
            return telemetry.extended_sys_state(self.landed_state)
        if name in ESTIMATE_STREAMS:
            est = self.estimate()
            e_ms = t_ms if est.t_s == self.t_s else round(est.t_s * 1000.0) & 0xFFFFFFFF
            if name == "attitude":
                return telemetry.attitude(e_ms, est.r_body_to_ned, est.omega_frd_rad_s)
            if name == "attitude_quaternion":
                return telemetry.attitude_quaternion(e_ms, est.r_body_to_ned, est.omega_frd_rad_s)
            if name == "local_position_ned":
                return telemetry.local_position_ned(e_ms, est.p_ned_m, est.v_ned_m_s)
            return telemetry.global_position_int(e_ms, home, est.p_ned_m, est.v_ned_m_s,
                                                 est.r_body_to_ned)
        if name == "highres_imu":
            acc = (0.0, 0.0, 0.0) if v.on_ground else acceleration(self.plant_params, pl,
                                                                    v.thrust_n)
            return telemetry.highres_imu(self.t_s, pl.r_body_to_ned, v.omega_frd_rad_s, acc,
                                         self.plant_params.gravity_m_s2,
                                         home.alt_amsl_m - pl.p_ned_m[2])
        if name == "home_position":
            return telemetry.home_position(home, self.t_s)
        if name == "gps_global_origin":
            return telemetry.gps_global_origin(home, self.t_s)
        if name == "attitude_target":
            return telemetry.attitude_target(t_ms, self.omega_cmd, self.thrust_norm_cmd)
        if name in telemetry.SILENT_STREAMS:
            return None  # scheduled for the data-rate budget only (telemetry.SILENT_STREAMS)
        raise KeyError(name)

    def _echo(self, link: Link) -> Any:
        """ATTITUDE_TARGET as PX4's stream sends it: in body-rate OFFBOARD only once a new rate
        setpoint has arrived since the last one (PX4 sends when vehicle_rates_setpoint was
        updated), with the rates taken; in other modes while armed, the cascade's rates."""
        inp = self.offboard
        if self.mode == Mode.OFFBOARD and inp.kind == "rates":
            if inp.last_t_s <= link.echoed_t_s:
                return None
            link.echoed_t_s = inp.last_t_s
            t_ms = int(inp.last_t_s * 1000.0) & 0xFFFFFFFF
            return telemetry.attitude_target(t_ms, inp.omega_frd_rad_s, inp.thrust_norm)
        if not self.armed:
            return None
        return telemetry.attitude_target(self.time_boot_ms, self.omega_cmd, self.thrust_norm_cmd)

    def truth_record(self) -> dict[str, Any]:
        v = self.vehicle
        pl = v.plant
        return {
            "kind": "state", "t_s": round(pl.t_s, 6), "time_boot_ms": self.time_boot_ms,
            "p_ned_m": list(pl.p_ned_m), "v_ned_m_s": list(pl.v_ned_m_s),
            "q_wxyz": list(telemetry.quaternion_wxyz(pl.r_body_to_ned)),
            "omega_frd_rad_s": list(v.omega_frd_rad_s), "d_ned_m_s2": list(pl.d_ned_m_s2),
            "thrust_n": v.thrust_n, "thrust_norm_cmd": self.thrust_norm_cmd,
            "omega_cmd_frd_rad_s": list(self.omega_cmd),
            "rate_cmd_frd_rad_s": list(v.rate_cmd_frd_rad_s), "mass_kg": self.plant_params.mass_kg,
            "mode": self.mode.name, "armed": self.armed, "on_ground": v.on_ground,
        }

    def _handle(self, link: int, msg: Any) -> None:
        commands.handle(self, link, msg)
