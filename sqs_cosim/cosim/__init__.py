"""The co-simulation master, organized by role (after libcosim): slaves that are stepped
(the plant FMU, the controller), a fixed-step algorithm that owns integer time and the step
order, observers that see every step (recorder, progress), and manipulators that change
inputs (ocean current, faults)."""
