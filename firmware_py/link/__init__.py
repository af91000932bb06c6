"""MAVLink links of the firmware to the outside: the ground-station link (``gcs.GcsLink``) and its protocols."""
