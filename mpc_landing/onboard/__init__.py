"""What flies: the estimator, the sequencer and the lander (imports nothing from sim/)."""
