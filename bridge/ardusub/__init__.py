"""The ArduSub profile: the controller on a real ArduSub's terms, and an emulated ArduSub in
front of the plant FMU that behaves as ArduSub does on the wire.

Every fact about ArduSub here was read at the ArduPilot sources (github.com/ArduPilot/ardupilot;
each module names the files), and none of ArduPilot's code is used. One job per module:

    constants   ArduSub's numbers: modes, heartbeat flags, SERVOn_FUNCTION values, loop rates
    joystick    MANUAL_CONTROL -> RC override PWM (the joystick transform), and MANUAL mode's
                RC -> normalised mixer inputs
    rc          RC channels: overrides, their timeout, radio_in as ArduSub keeps it
    mixer       the vectored-6DOF factor table and mixer, PWM, the spool-up ramp
    params      the emulated parameters: defaults, the vehicle's setup, a TOML file
    failsafe    the pilot-input and GCS failsafes
    streams     telemetry on request: stream groups (SRn_*) and message intervals
    autopilot   the emulated ArduSub itself: arming, modes, commands, inputs, outputs
    vehicle     `ArduSubMode`: the emulation as the run skeleton's controller slave, in the
                plant process (`plant --autopilot ardusub`); `emulation_summary`
    sitl_emulator  the emulation as ArduSub SITL: its own process on the real binary's
                command line, its physics across SITL's JSON link (`run --autopilot ardusub`)
    state       controller side: the 12-state from ATTITUDE and LOCAL_POSITION_NED
    inputs      controller side: the law's output as MANUAL_CONTROL or passthrough PWM
    station     controller side: the surface station (setup, driving, the watchdog), and
                `ArduSubProfile`, the station in the controller process
    table       both sides: the vehicle file's [ardusub] table, `require_ardusub_table`
"""
