"""The plant behind ArduPilot SITL's JSON physics link (`sqs-cosim plant --sitl ardupilot`), so
that real ArduSub SITL flies our plant. Read at libraries/SITL/SIM_JSON.cpp and its examples;
none of ArduPilot's code is used.

    wire     the packets and replies, the frame bookkeeping, SITL's depth: pure functions
    server   `SitlJsonMode`: the link as the run skeleton's controller slave
    summary  summary.json's `sitl` section
"""
