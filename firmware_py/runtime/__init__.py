"""The process around the hot path: fixed-rate scheduler, clocks (wall, lockstep, fake), timing statistics,
and the process entry (``main``: wiring, command line, signals)."""
