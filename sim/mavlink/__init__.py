"""The simulator as an autopilot: every simulated UAV a MAVLink endpoint (UDP), PX4 or ArduPilot flavour.

* :mod:`sim.mavlink.fleet` -- N UAVs in one process on the true dynamics, real time on their own clock;
* :mod:`sim.mavlink.endpoint` -- one UAV's UDP MAVLink endpoint (commands, params, telemetry streams);
* :mod:`sim.mavlink.autopilot` -- one UAV's arming / mode / setpoint / failsafe state machine;
* :mod:`sim.mavlink.inner_loop` -- the position / velocity / acceleration cascade that makes the force;
* :mod:`sim.mavlink.px4`, :mod:`sim.mavlink.ardupilot` -- what differs (:mod:`sim.mavlink.flavour`);
* :mod:`sim.mavlink.params`, :mod:`sim.mavlink.telemetry` -- parameter encoding, telemetry messages.

Run alone: ``python -m sim.mavlink --n 3 --flavour px4`` (see :mod:`sim.mavlink.__main__`).
"""
