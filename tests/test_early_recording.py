"""analyze warns when a run's recorded frames start before the spin-up transient measured at its speed."""

import drumflow.io.reference as reference
from drumflow import pipeline
from drumflow.sim import preset, with_overrides

MEASURED = {6.0: 0.40, 10.0: 0.26, 15.0: 0.36}


def test_the_nearest_measured_speed_decides(monkeypatch):
    monkeypatch.setattr(reference, "read_transient", lambda: MEASURED)
    assert pipeline.early_recording({"protocol.transient_turns": 1.0, "drum.rpm": 6.0}) == ""
    why = pipeline.early_recording({"protocol.transient_turns": 0.2, "drum.rpm": 5.0})
    assert why.startswith("recording starts after 0.2 transient turns") and "measured at 6 rpm (0.40 turns" in why
    assert "measured at 15 rpm" in pipeline.early_recording({"protocol.transient_turns": 0.3, "drum.rpm": -20.0})
    assert pipeline.early_recording({"drum.rpm": 6.0}) == ""  # an import: no protocol recorded
    monkeypatch.setattr(reference, "read_transient", lambda: {})
    assert pipeline.early_recording({"protocol.transient_turns": 0.0, "drum.rpm": 6.0}) == ""


def test_analyze_warns_once_for_a_run_recorded_in_its_transient(monkeypatch, tmp_path):
    monkeypatch.setattr(reference, "read_transient", lambda: MEASURED)
    cfg = with_overrides(preset("quick"), **{
        "drum.diameter": 0.05, "drum.rpm": 10.0, "beads.count": 60, "protocol.settle_time": 0.2,
        "protocol.transient_turns": 0.02, "protocol.record_turns": 0.05, "protocol.frames": 8})
    run = tmp_path / "r.h5"
    pipeline.simulate_to_file(cfg, run)
    messages = []
    pipeline.analyze_files([run], tmp_path / "f.nc", log=messages.append)
    early = [m for m in messages if "recording starts after 0.02 transient turns" in m]
    assert len(early) == 1 and early[0].startswith("warning: ")
    # the trajectory records it too: when its frames start and the spin-up measured near its speed
    from drumflow.io import read_trajectory

    rec = read_trajectory(run).steady_state
    assert rec["recording_starts_after_turns"] == 0.02 and rec["measured_at_rpm"] == 10.0
    assert rec["measured_transient_turns"] == 0.26 and rec["steady"] is False and "transient.json" in rec["source"]
