"""Hardware abstraction: the links that fill ``core.state`` and carry ``core.out`` to the thrusters.

- ``sim.SimLink``      the plant over MAVLink HIL (ODOMETRY in, HIL_ACTUATOR_CONTROLS out), lockstep or real time
- ``mavframe``         allocation-light MAVLink 2 framing for those two messages
"""
