"""Software-in-the-loop plant: 6-DOF double-hull AUV model served over MAVLink HIL."""
import os as _os

# pymavlink picks its wire protocol and dialect when it is first imported: MAVLink 2, common dialect.
_os.environ.setdefault("MAVLINK20", "1")
_os.environ.setdefault("MAVLINK_DIALECT", "common")
