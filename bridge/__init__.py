"""The MAVLink side of sqs-cosim. `state_codec` holds what crosses the link, as pure
functions, so that the in-process mode applies exactly the quantization MAVLink applies."""
