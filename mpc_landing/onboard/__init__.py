"""What flies: the estimator, the sequencer and the lander (imports neither the links nor the world)."""
