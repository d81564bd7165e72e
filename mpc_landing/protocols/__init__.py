"""The bytes on each wire, shared by a link and its emulator and owned by neither: AT commands,
navdata and PaVE (the AR.Drone 2.0), MAVLink frames and the autopilots' flavours."""
