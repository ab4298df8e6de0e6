"""The MAVLink side of sqs-cosim, installed as `sqs_cosim.bridge`: the link (framing,
signing, policy, tlog), the vehicle's end with its controller proxies, the controller's end,
and the launcher of `sqs-cosim run`. What crosses the link is quantized by
`sqs_cosim.cosim.state_codec`, which the in-process mode shares."""
