"""The campaign benchmark's targets are judged on plain Python values (its JSON is printable) and the command's
option is wired (the figures themselves are measured by ``python -m firmware_py.bench --campaign``)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from firmware_py.bench import campaign
from firmware_py.bench.suite import main


def test_targets_are_plain_booleans_and_judge_the_figures():
    f = {"inprocess_vs_lockstep": 3.5, "inprocess_realtime_factor": np.float64(240.0), "identical": True,
         "pool_speedup_2": 1.8, "dask_speedup_2": 1.6, "dask_overhead": 0.05}
    t = campaign.targets(f)
    json.dumps(t)
    met = {name: m for name, m, _f in t}
    assert met["in-process flight >= 3x faster than the lockstep processes"] is True
    assert met["in-process flight >= 250x real time"] is False
    assert met["Dask LocalCluster: 2 workers >= 1.7x one worker"] is False
    assert met["Dask overhead over the pool < 10 %"] is True


def test_bad_option_is_one_line_exit_2(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--campaign", "--steps", "5"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--steps" in err
