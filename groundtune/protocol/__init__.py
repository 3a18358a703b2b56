"""Sans-I/O state machines (time passed in, events in, commands out).

- ``params``   PARAM_SET -> PARAM_VALUE matching, retries, value encodings
- ``session``  the Learn-to-Fly tuning procedure as a transition table
"""
