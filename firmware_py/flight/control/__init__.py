"""Controllers: the paper's PID loops (eqs. 10-19) and LQR state feedback (eqs. 20-26)."""
from firmware_py.flight.control.lqr import LqrController
from firmware_py.flight.control.pid import Pid, PidController

__all__ = ["Pid", "PidController", "LqrController"]
