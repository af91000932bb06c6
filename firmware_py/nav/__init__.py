"""Navigation: the error-state Kalman filter (ekf.py) and the navigation source with its health (navigator.py)."""
