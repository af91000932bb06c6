"""Ground control: mission files, MAVLink mission/command/param clients, telemetry logs, plots, and the auv-sim launcher."""
import os as _os

# pymavlink picks its wire protocol and dialect when it is first imported: MAVLink 2, common dialect.
_os.environ.setdefault("MAVLINK20", "1")
_os.environ.setdefault("MAVLINK_DIALECT", "common")
