"""Virtual CNC: a GRBL 1.1 controller (protocol, planner, motion in simulated
time, faults) on a pseudo-terminal."""
