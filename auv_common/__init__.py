"""What the three programs share, depending on none of them: MAVLink framing, connection strings, geodesy,
frame numbers, child processes and CPU choice, TOML files, the one-line-error command line.

- ``mavframe``   allocation-light MAVLink 2 framing (the HIL link's two ends)
- ``urls``       connection strings checked before pymavlink would misread them
- ``geo``        lat/lon <-> local NED about home
- ``frames``     MAV_FRAME numbers of the mission protocol
- ``child``      child processes started, stopped by PID, logged
- ``cpu``        the idlest allowed CPU, for pinning
- ``tomlfile``   TOML reading with one-line errors, atomic file replace
- ``cli``        the command-line parser of every program: one-line usage errors, exit 2
- ``signing``    MAVLink 2 signing: the verifier, the signing clock, the key store (the vehicle and auv-gcs)
"""
import os as _os

# pymavlink picks its wire protocol and dialect when it is first imported: MAVLink 2, common dialect.
_os.environ.setdefault("MAVLINK20", "1")
_os.environ.setdefault("MAVLINK_DIALECT", "common")
