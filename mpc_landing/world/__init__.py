"""The simulated world: truth plant, ground robot, camera, contact, wind, centering."""
