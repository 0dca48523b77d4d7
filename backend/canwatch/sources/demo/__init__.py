"""The built-in demo robot: a deterministic, simulated FRC robot on two SystemCore buses.

It exists so the dashboard has something true to show on a machine with no hardware,
and so tests and the browser e2e test have a known log. The same seed gives the same
frames, and a shorter log is an exact prefix of a longer one.

=================  ===================================================================
module             what it holds
=================  ===================================================================
``script.py``      the 170 s match cycle (phases, heartbeat match data) and the fault
                   schedule, with their tables
``devices.py``     every device and its frame streams (ids, periods, dlc), the bus load
``physics.py``     the robot model stepped every 10 ms: swerve, arm, intake,
                   pneumatics, battery sag, motor heat
``payloads.py``    per stream, the physical values, packed by the frame spec's encoder
                   (the monitor's own specs; CTRE stand-ins from ``standins/``)
``robot.py``       generation: grids, CAN arbitration timing, :class:`DemoRobot`,
                   :func:`write_demo_log`, the live :class:`DemoSource`
``standins/``      INVENTED layouts of the CTRE Phoenix 6 frames (demo only)
=================  ===================================================================

Adding a device is an entry in :data:`DEMO_DEVICES` (plus value builders in
``payloads.py`` for a new family); adding a fault is an entry in :data:`DEMO_FAULTS`
(plus what the physics does about it).
"""

from canwatch.sources.demo.devices import (
    BUS_MAIN,
    BUS_SWERVE,
    BUSES,
    DEMO_DEVICES,
    HEARTBEAT_ID,
    NI_STATUS_ID,
    DemoDevice,
    DemoStream,
)
from canwatch.sources.demo.robot import DemoRobot, DemoSource, write_demo_log
from canwatch.sources.demo.script import (
    CYCLE_S,
    DEFAULT_START_TIME,
    DEMO_FAULTS,
    MATCH_PHASES,
    DemoFault,
    MatchPhase,
    match_number_for_cycle,
    match_phase_at,
    match_time_at,
)

__all__ = [
    "BUSES",
    "BUS_MAIN",
    "BUS_SWERVE",
    "CYCLE_S",
    "DEFAULT_START_TIME",
    "DEMO_DEVICES",
    "DEMO_FAULTS",
    "HEARTBEAT_ID",
    "MATCH_PHASES",
    "NI_STATUS_ID",
    "DemoDevice",
    "DemoFault",
    "DemoRobot",
    "DemoSource",
    "DemoStream",
    "MatchPhase",
    "match_number_for_cycle",
    "match_phase_at",
    "match_time_at",
    "write_demo_log",
]
