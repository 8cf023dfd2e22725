"""The /wind channel: the air velocity at the load, read back from a real MCAP file
(CRCs checked); runs in still air have no /wind topic."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from slcli.outputs.mcap import read_topic_messages, write_run_mcap


def test_wind_channel_round_trip(make_runlog, tmp_path: Path) -> None:
    log = make_runlog()
    t = log.t_s
    log.wind_velocity_mps = np.stack([3.0 + np.sin(t), 0.5 * np.cos(3 * t), -0.1 * t], axis=1)
    path = tmp_path / "wind.mcap"
    write_run_mcap(path, log, config_yaml="", run_metadata={}, scene_rate_hz=10.0)
    messages = read_topic_messages(path, "/wind")
    assert len(messages) == t.size
    read = np.array([[m.velocity_x_mps, m.velocity_y_mps, m.velocity_z_mps] for _, m in messages])
    assert np.array_equal(read, log.wind_velocity_mps)
    assert [m.timestamp_s for _, m in messages] == list(t)


def test_still_air_has_no_wind_topic(make_runlog, tmp_path: Path) -> None:
    path = tmp_path / "still.mcap"
    write_run_mcap(path, make_runlog(), config_yaml="", run_metadata={}, scene_rate_hz=10.0)
    with pytest.raises(KeyError, match="/wind"):
        read_topic_messages(path, "/wind")
