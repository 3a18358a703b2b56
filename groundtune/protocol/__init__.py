"""Sans-I/O state machines (time passed in, events in, commands out).

- ``params``           PARAM_SET -> PARAM_VALUE matching, retries (the parameter client)
- ``param_messages``   its events, commands and results, and the value encodings
- ``session``          the Learn-to-Fly tuning procedure as a transition table (the handlers)
- ``session_steps``    its states, deadlines and the steps the handlers lead to
- ``session_config``, ``session_events``, ``session_commands``  its configuration, the events
                       it takes in and the commands it gives its driver
- ``flight_condition`` the condition a maneuver must be flown at (airspeed, altitude, level)
- ``flight_modes``     real autopilots' flight modes and a sans-I/O mode change
- ``stick_stream``     the pitch stick streamed to real autopilots (RC override, MANUAL_CONTROL)
"""
