"""The SQS controller as an FMI co-simulation FMU (`sqs-cosim export controller`): the C law
of `sqs_cosim.controller` under the plant FMU's FMI instance layer, with the reference in C and
the offline design in the FMU's resources. See docs/controller-fmu.md."""
