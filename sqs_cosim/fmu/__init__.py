"""Hosting any FMU (FMI 2.0 or 3.0): what its archive holds, the co-simulation slave, our
model-exchange integrator, and the reader of an SSP system of FMUs."""
