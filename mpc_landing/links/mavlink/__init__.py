"""The MAVLink vehicle backend (PX4, ArduPilot): the client, an emulated autopilot, and the
codec's boundary (pymavlink, the optional extra ``[mavlink]``)."""
