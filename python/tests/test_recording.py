"""Recordings as DataFrames: a finished one and one whose station was SIGKILLed."""

from __future__ import annotations

import warnings

import pandas as pd
import pytest

from mochi_swarm.analysis import IncompleteRecording, open_recording, units, with_units


@pytest.fixture(scope="module")
def finished(finished_recording):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a finished file opens without a warning
        return open_recording(finished_recording)


def test_one_frame_per_blimp_and_channel_with_an_absolute_utc_index(finished):
    assert finished.complete and finished.error is None
    # The third blimp was heard (by MAC) before the roster adopted it as mochi-03.
    assert finished.blimps == ["02:4d:42:00:00:02", "mochi-01", "mochi-02", "mochi-03"]
    tel = finished.frame("mochi-01", "telemetry")
    assert isinstance(tel.index, pd.DatetimeIndex) and str(tel.index.tz) == "UTC"
    assert tel.index.is_monotonic_increasing and len(tel) > 10
    start = pd.Timestamp(finished.station["start_unix_ns"], unit="ns", tz="UTC")
    assert abs((tel.index[0] - start).total_seconds()) < 60
    assert {"height", "height_sp", "motors.0", "balloon.kind"} <= set(tel.columns)
    assert tel["height"].dtype == float
    for ch in ("heartbeat", "camera", "link"):
        assert len(finished["mochi-02", ch]) > 0, ch


def test_units_are_in_the_metadata_and_can_go_into_the_names(finished):
    tel = finished.frame("mochi-01", "telemetry")
    u = units(tel)
    assert u["height"] == "m" and u["yaw_rate"] == "rad/s" and u["t_ms"] == "ms"
    assert units(finished.frame("mochi-01", "heartbeat"))["battery_mv"] == "mV"
    assert "height [m]" in with_units(tel).columns


def test_text_fields_are_categoricals_and_none_is_a_value_not_nan(finished):
    tel = finished.frame("mochi-01", "telemetry")
    kind = tel["balloon.kind"]
    assert isinstance(kind.dtype, pd.CategoricalDtype)
    assert not kind.isna().any() and "None" in set(kind)
    hb = finished.frame("mochi-01", "heartbeat")
    assert isinstance(hb["mode"].dtype, pd.CategoricalDtype) and not hb["mode"].isna().any()
    assert {"Stop", "Auto"} <= set(hb["mode"])


def test_events_and_the_command_audit(finished):
    ev = finished.events
    assert isinstance(ev["level"].dtype, pd.CategoricalDtype) and "info" in set(ev["level"])
    assert "adopted" in set(ev["kind"])
    cmd = finished.commands
    adds = cmd[cmd["method"].isin(["roster.add", "RosterAdd"])]
    assert len(adds) == 1 and bool(adds["ok"].iloc[0])
    assert adds["client_name"].iloc[0] == "pytest-rec" and adds["latency_ms"].iloc[0] >= 0
    modes = cmd[cmd["method"].isin(["blimp.set_mode", "SetMode"])]
    assert len(modes) == 6 and modes["ok"].all()
    assert (modes["answered"] >= modes.index).all()
    assert "mochi-03" in finished.roster


def test_raw_frames_and_link_events(finished):
    fr = finished.frames
    assert {"rx", "tx"} <= set(fr["dir"]) and "accepted" in set(fr["verdict"])
    assert len(finished.link) > 0


def test_a_killed_recording_opens_with_a_warning_naming_what_was_recovered(killed_recording):
    with pytest.warns(IncompleteRecording, match=r"recovered \d+ messages, [\d.]+ s from") as w:
        rec = open_recording(killed_recording)
    assert not rec.complete and rec.messages > 100
    assert str(rec.messages) in str(w[0].message)
    tel = rec.frame("mochi-01", "telemetry")
    assert len(tel) > 5 and tel.index.is_monotonic_increasing
    assert (rec.end - rec.start).total_seconds() > 1


def test_a_truncated_copy_of_a_finished_recording_keeps_its_whole_chunks(finished_recording, tmp_path):
    data = finished_recording.read_bytes()
    cut = tmp_path / "cut.mcap"
    # A third: the end of a file is its summary (schemas, indexes), so the cut must reach
    # into the chunks.
    cut.write_bytes(data[: len(data) // 3])
    with pytest.warns(IncompleteRecording):
        rec = open_recording(cut)
    full = open_recording(finished_recording)
    assert 0 < rec.messages < full.messages
    assert len(rec.frame("mochi-01", "telemetry")) <= len(full.frame("mochi-01", "telemetry"))


def test_unknown_channel_names_the_choices(finished):
    with pytest.raises(KeyError, match="telemetry, heartbeat"):
        finished.frame("mochi-01", "telemtry")
