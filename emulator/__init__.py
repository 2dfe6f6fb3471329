"""The world stand-in: emulated autopilots (PX4 / ArduCopter over MAVLink), worlds,
sensors and the radio. Never imports ``fp_flight``, except in the mission harness
(``emulator.harness``)."""
