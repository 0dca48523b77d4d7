"""The demo's physics: swerve drive, arm, intake, pneumatics, battery and motor heat.

A small model stepped every 10 ms of log time (the fastest frame period): the driver's
stick and the autonomous routine command a swerve chassis, an arm, an intake and a
double solenoid; the currents they draw sag a battery and heat the motors. Frame value
builders (``payloads.py``) only read the state. All randomness comes from the run's one
RNG, drawn in a fixed order, so a seed gives the same robot every time.

PDH channel map: 0-3 drive Talons, 4-7 steer SPARKs, 8 arm, 9 intake, 10 pneumatic hub,
11-19 unused; low-current fused channels 20 SystemCore, 21 radio, 22 CAN sensors,
23 (switchable) LEDs.
"""

from __future__ import annotations

import math
import random

from canwatch.sources.demo.devices import (
    ARM_SPARK,
    BUS_MAIN,
    BUS_SWERVE,
    INTAKE_SPARK,
    MODULES,
    SPARKS,
    STEER_SPARKS,
)
from canwatch.sources.demo.script import (
    AUTO,
    CYCLE_US,
    DEMO_FAULTS,
    TELEOP,
    US,
    brownout_at,
    device_silent,
    dropped_out,
    has_reset,
    heartbeat_lost,
    match_phase_at,
    unpowered,
)

SIM_DT_US = 10_000  # physics step: 10 ms, the fastest frame period
SIM_DT = SIM_DT_US / US

# Low-current fused channels 20-23 (SystemCore, radio, CAN sensors, LEDs): constant draw.
LOW_CHANNEL_AMPS = (1.8, 0.7, 0.35, 1.2)
LOW_CHANNEL_AMPS_TOTAL = sum(LOW_CHANNEL_AMPS)

_INTAKE_KEY = f"spark{INTAKE_SPARK}"  # its key in the device table
ARM_KEY = f"spark{ARM_SPARK}"
BROWNOUT_VOLTS = 6.1  # the battery under a brownout fault
_CUT_OFF = tuple(f.device for f in DEMO_FAULTS if f.kind == "device_silent" and f.device)


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


_MODULE_POS = ((0.28, 0.28), (0.28, -0.28), (-0.28, 0.28), (-0.28, -0.28))  # x fwd, y left
_MAX_SPEED = 4.8  # m/s at full duty
_ACCEL_LIMIT = 5.0  # m/s^2, chassis command slew limit
_ALPHA_LIMIT = 8.0  # rad/s^2
DRIVE_FREE_RPS = 95.0  # Kraken-class free speed, rotor rev/s
_STEER_RATE = 12.0  # rad/s of the module at full steer duty
_STEER_GEAR = 150 / 7
_ARM_GEAR = 60.0
_ARM_STOW, _ARM_DOWN, _ARM_SCORE = 0.35, 0.0, 1.7  # rad
_R_BATTERY = 0.011  # ohm: a good battery plus main wiring
_AMBIENT_C = 24.0


class Physics:
    """Robot state stepped every 10 ms of log time; frame builders only read it."""

    def __init__(self, rng: random.Random) -> None:
        self.rng = rng
        # Driver stick: sums of slow sines with seeded amplitudes/frequencies/phases.
        self.stick = [
            [
                (rng.uniform(0.6, 1.4), rng.uniform(0.05, 0.25), rng.uniform(0, 2 * math.pi))
                for _ in range(2)
            ]
            for _ in range(3)
        ]
        self.cancoder_offset = [rng.uniform(-0.5, 0.5) for _ in MODULES]
        self.arm_abs_offset = rng.uniform(0.0, 1.0)
        self.enabled = False
        self.alive0 = False  # can_s0 devices see a heartbeat and the robot is enabled
        self.alive1 = False  # the same on can_s1
        self.vx = self.vy = self.omega = 0.0
        self.yaw = 0.0
        self.angle = [0.0] * 4
        self.steer_duty = [0.0] * 4
        self.steer_rate = [0.0] * 4
        self.steer_pos = [0.0] * 4  # motor rotations
        self.drive_duty = [0.0] * 4
        self.drive_rps = [0.0] * 4
        self.drive_pos = [0.0] * 4
        self.drive_amps = [0.0] * 4
        self.drive_lag = [0.0] * 4  # commanded minus actual rotor rev/s
        self.steer_amps = [0.0] * 4
        self.arm_pos = _ARM_STOW
        self.arm_vel = 0.0
        self.arm_duty = 0.0
        self.arm_amps = 0.0
        self.arm_motor_pos = self.arm_pos * _ARM_GEAR / (2 * math.pi)
        self.intake_duty = 0.0
        self.intake_rpm = 0.0
        self.intake_pos = 0.0
        self.intake_amps = 0.0
        self.deployed = False
        self.pressure = 118.0
        self.compressor = False
        self.compressor_amps = 0.0
        self.solenoid_amps = 0.0
        self.total_amps = 0.0
        self.amp_hours = 0.0
        self.volts = 12.6
        self.spark_temp = {n: _AMBIENT_C + 4 for n in SPARKS}
        self.talon_temp = [_AMBIENT_C + 6] * 4
        #: Devices cut off the bus earlier this cycle: their status shows a sticky CAN fault.
        self.dropped_out: frozenset[str] = frozenset()
        self.has_reset: frozenset[str] = frozenset()  # rebooted this cycle (has reset)
        self.brownout = False  # a brownout fault holds now
        self.cycle = -1
        # Derived once per step for the frame builders.
        self.spark: dict[int, tuple[float, float, float, float]] = {
            n: (0.0, 0.0, 0.0, 0.0) for n in SPARKS
        }  # duty, amps, motor rpm, motor rotations
        self.pdh_amps = [0.0] * 18  # PDH channels 0-17 (see the channel map)

    # Mechanism targets by phase: (speed scale, arm target, intake duty, deployed, spike)
    def _script(self, ct: float) -> tuple[float, float, float, bool, bool]:
        if AUTO.start_s <= ct < AUTO.end_s:
            a = ct - AUTO.start_s
            if a < 0.5:
                return 0.0, _ARM_STOW, 0.0, False, False
            if a < 2.5:
                return 0.0, _ARM_SCORE, 0.1, False, False
            if a < 3.0:
                return 0.0, _ARM_SCORE, -0.7, False, False
            if a < 6.0:
                on = a >= 4.0
                return 1.0, _ARM_DOWN, 0.85 if on else 0.0, on, 5.0 <= a < 5.4
            if a < 10.0:
                return 1.0, _ARM_STOW, 0.1, False, False
            if a < 12.0:
                return 0.0, _ARM_SCORE, 0.1, False, False
            if a < 12.5:
                return 0.0, _ARM_SCORE, -0.7, False, False
            return 0.0, _ARM_STOW, 0.0, False, False
        # teleop: a 14 s intake -> drive -> score loop
        local = (ct - TELEOP.start_s) % 14.0
        if local < 2.5:
            return 0.35, _ARM_DOWN, 0.85, True, 1.0 <= local < 1.4
        if local < 8.0:
            return 1.0, _ARM_STOW, 0.1, False, False
        if local < 10.5:
            return 0.3, _ARM_SCORE, 0.1, False, False
        if local < 11.0:
            return 0.0, _ARM_SCORE, -0.7, False, False
        return 1.0, _ARM_STOW, 0.0, False, False

    def _drive_command(self, ct: float, scale: float) -> tuple[float, float, float]:
        if AUTO.start_s <= ct < AUTO.end_s:
            a = ct - AUTO.start_s
            if 3.0 <= a < 6.0:
                return -2.0, 0.3, 0.0
            if 6.0 <= a < 10.0:
                return 2.0, 0.0, 0.6
            return 0.0, 0.0, 0.0
        (a0, f0, p0), (a1, f1, p1) = self.stick[0]
        (a2, f2, p2), (a3, f3, p3) = self.stick[1]
        (a4, f4, p4), (a5, f5, p5) = self.stick[2]
        sin, w = math.sin, 2 * math.pi * ct
        out = (
            a0 * sin(w * f0 + p0) + a1 * sin(w * f1 + p1),
            a2 * sin(w * f2 + p2) + a3 * sin(w * f3 + p3),
            a4 * sin(w * f4 + p4) + a5 * sin(w * f5 + p5),
        )
        vx, vy, om = out[0] * 1.2, out[1] * 1.0, out[2] * 1.1
        speed = math.hypot(vx, vy)
        if speed > 3.2:  # the driver rarely holds full stick
            vx, vy = vx * 3.2 / speed, vy * 3.2 / speed
        return vx * scale, vy * scale, om * scale

    def step(self, t_us: int) -> None:
        cycle, ct_us = divmod(t_us, CYCLE_US)
        ct = ct_us / US
        dt = SIM_DT
        if cycle != self.cycle:
            # Each cycle is the next match, minutes later in reality: a fresh battery, a
            # filled tank, motors cooled down, sticky faults cleared in the pit.
            self.cycle = cycle
            self.amp_hours = 0.0
            self.pressure = 118.0
            for n in SPARKS:
                self.spark_temp[n] = _AMBIENT_C + 4
            self.talon_temp[:] = [_AMBIENT_C + 6] * 4
        phase = match_phase_at(ct)
        enabled = phase.enabled
        alive0 = enabled and not heartbeat_lost(BUS_MAIN, ct)
        alive1 = enabled and not heartbeat_lost(BUS_SWERVE, ct)
        intake_gone = device_silent(_INTAKE_KEY, ct)
        self.dropped_out = frozenset(k for k in _CUT_OFF if dropped_out(k, ct))
        arm_off = unpowered(ARM_KEY, ct)  # rebooting: no power, no output
        self.has_reset = frozenset({ARM_KEY} if has_reset(ARM_KEY, ct) else ())
        self.brownout = brownout_at(ct)
        self.enabled, self.alive0, self.alive1 = enabled, alive0, alive1

        if enabled:
            scale, arm_target, intake, deployed, spike = self._script(ct)
            vx, vy, om = self._drive_command(ct, scale)
        else:
            arm_target, intake, deployed, spike = self.arm_pos, 0.0, self.deployed, False
            vx = vy = om = 0.0
        # Slew-limit the chassis command as robot code does, so reversals do not spike
        # the drive current beyond what a real battery would show.
        lim, lim_om = _ACCEL_LIMIT * dt, _ALPHA_LIMIT * dt
        vx = self.vx + _clamp(vx - self.vx, -lim, lim)
        vy = self.vy + _clamp(vy - self.vy, -lim, lim)
        om = self.omega + _clamp(om - self.omega, -lim_om, lim_om)
        self.vx, self.vy, self.omega = vx, vy, om
        self.yaw += om * dt

        # Controller idle draw is ~0.15-0.2 A; the rest scales with output.
        # Swerve: each module's velocity from the chassis command; steer toward it,
        # flipping the wheel rather than turning more than 90 degrees.
        angle, steer_duty, steer_rate, steer_pos = (
            self.angle,
            self.steer_duty,
            self.steer_rate,
            self.steer_pos,
        )
        drive_duty, drive_rps, drive_pos, drive_lag = (
            self.drive_duty,
            self.drive_rps,
            self.drive_pos,
            self.drive_lag,
        )
        drive_amps, steer_amps = self.drive_amps, self.steer_amps
        hypot, atan2, cos, pi = math.hypot, math.atan2, math.cos, math.pi
        steer_gear = dt * _STEER_GEAR / (2 * pi)
        for i, (rx, ry) in enumerate(_MODULE_POS):
            mvx, mvy = vx - om * ry, vy + om * rx
            speed = hypot(mvx, mvy)
            a = angle[i]
            err = (atan2(mvy, mvx) - a + pi) % (2 * pi) - pi if speed > 0.05 else 0.0
            if err > pi / 2:
                err -= pi
                speed = -speed
            elif err < -pi / 2:
                err += pi
                speed = -speed
            sd = _clamp(err * 1.5, -0.5, 0.5) if alive0 else 0.0
            rate = sd * _STEER_RATE
            steer_duty[i], steer_rate[i] = sd, rate
            angle[i] = (a + rate * dt + pi) % (2 * pi) - pi
            steer_pos[i] += rate * steer_gear
            steer_amps[i] = 0.15 + 9.0 * abs(sd)
            # Drive Talons are on can_s1.
            dd = _clamp(speed / _MAX_SPEED * cos(err), -1.0, 1.0) if alive1 else 0.0
            drive_duty[i] = dd
            lag = dd * DRIVE_FREE_RPS - drive_rps[i]
            drive_lag[i] = lag
            rps = drive_rps[i] + lag * dt / 0.12
            drive_rps[i] = rps
            drive_pos[i] += rps * dt
            drive_amps[i] = min(40.0, 0.2 + 24.0 * abs(dd) + 0.15 * abs(lag))

        # Arm: P + gravity feed-forward; brake mode holds it while disabled.
        if alive0 and not arm_off:
            duty = 2.0 * (arm_target - self.arm_pos) - 0.4 * self.arm_vel
            duty = _clamp(duty + 0.07 * math.cos(self.arm_pos), -0.55, 0.55)
            vel_target = (duty - 0.07 * math.cos(self.arm_pos)) * 3.2
        else:
            duty, vel_target = 0.0, 0.0
        self.arm_duty = duty
        self.arm_vel += (vel_target - self.arm_vel) * dt / 0.15
        self.arm_pos = _clamp(self.arm_pos + self.arm_vel * dt, -0.05, 1.9)
        self.arm_motor_pos += self.arm_vel * dt * _ARM_GEAR / (2 * math.pi)
        self.arm_amps = 0.0 if arm_off else 0.15 + 30.0 * abs(duty)

        # Intake: runs only while its SPARK sees the heartbeat (not while unplugged).
        idut = intake if alive0 and not intake_gone else 0.0
        self.intake_duty = idut
        self.intake_rpm += (idut * 11000 - self.intake_rpm) * dt / 0.08
        self.intake_pos += self.intake_rpm / 60 * dt
        self.intake_amps = 0.15 + 14.0 * abs(idut) + (18.0 if spike and idut else 0.0)

        # Pneumatics: each deploy/retract spends air; compressor closed loop 95-120 psi
        # only while the hub is enabled.
        if deployed != self.deployed:
            self.pressure -= 3.5
            self.deployed = deployed
        self.pressure -= 0.02 * dt
        if not alive0 or self.pressure >= 120.0:
            self.compressor = False
        elif self.pressure < 95.0:
            self.compressor = True
        if self.compressor:
            self.pressure += 1.0 * dt
        self.compressor_amps = 9.5 if self.compressor else 0.0
        self.solenoid_amps = 0.2 if alive0 else 0.0  # one coil held while enabled

        self.total_amps = (
            sum(self.drive_amps)
            + sum(self.steer_amps)
            + self.arm_amps
            + self.intake_amps
            + self.compressor_amps
            + self.solenoid_amps
            + LOW_CHANNEL_AMPS_TOTAL
        )
        self.amp_hours += self.total_amps * dt / 3600
        self.volts = 12.62 - 0.16 * self.amp_hours - _R_BATTERY * self.total_amps
        if self.brownout:
            self.volts = min(self.volts, BROWNOUT_VOLTS)

        # Motor temperature: I^2 heating against a slow cool-down toward ambient.
        spark_amps = (*self.steer_amps, self.arm_amps, self.intake_amps)
        temps = self.spark_temp
        for n, amps in zip(SPARKS, spark_amps, strict=True):
            temp = temps[n]
            temps[n] = temp + dt * (0.0012 * amps * amps - (temp - _AMBIENT_C) / 300)
        temps4 = self.talon_temp
        for i, amps in enumerate(self.drive_amps):
            temp = temps4[i]
            temps4[i] = temp + dt * (0.0008 * amps * amps - (temp - _AMBIENT_C) / 400)

        to_rpm = 60 / (2 * math.pi)
        spark = self.spark
        for i, n in enumerate(STEER_SPARKS):
            spark[n] = (
                self.steer_duty[i],
                self.steer_amps[i],
                self.steer_rate[i] * _STEER_GEAR * to_rpm,
                self.steer_pos[i],
            )
        spark[ARM_SPARK] = (
            self.arm_duty,
            self.arm_amps,
            self.arm_vel * _ARM_GEAR * to_rpm,
            self.arm_motor_pos,
        )
        spark[INTAKE_SPARK] = (
            self.intake_duty,
            self.intake_amps,
            self.intake_rpm,
            self.intake_pos,
        )
        ch = self.pdh_amps
        ch[0:4] = self.drive_amps
        ch[4:8] = self.steer_amps
        ch[8], ch[9] = self.arm_amps, self.intake_amps
        ch[10] = self.compressor_amps + self.solenoid_amps + 0.15  # + the hub itself
