"""Parameters and stored configuration: the parameter table (AP_Param), the process's own parameters, the
gains file (``data/gains.toml``, designed offline) and the parameter store kept across restarts."""
