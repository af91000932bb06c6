"""The hot path, in the order data flows through it every tick:

- ``topics``      every message between the blocks (one preallocated instance each, one writer)
- ``guidance/``   state + mission -> heading, depth and speed setpoints (eqs. 2-7)
- ``control/``    setpoints -> body wrench: PID (eqs. 10-19) or LQR (eqs. 20-26), anti-windup
- ``allocation/`` wrench -> four thrusts: exponential law (eq. 27), mixing, asymmetric saturation
- ``core``        ``AutopilotCore.step``: one allocation-free pass through the above
- ``modes``       the flight modes (ArduSub numbers)

Nothing here imports pymavlink, the links, the runtime or any other package of the project.
"""
