"""The flight side's links: the AR.Drone client, the MAVLink client, the ground robot's
odometry link and the camera streams.  They import neither the simulated world nor the
emulators."""
