"""sqs-cosim: FMI co-simulation and MAVLink hardware-in-the-loop for the SQS-adaptive
AUV tracking controller of Kumar, Dasgupta & Kumar (ASME JDSMC 2008)."""

__version__ = "0.1.0"
