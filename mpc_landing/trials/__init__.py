"""Orchestration: the one loop (``fly``), the simulated landing, the live trials (offboard
and target modes), their safety stops, rehearsals and drills, the flight log and results."""
