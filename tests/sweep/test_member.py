"""A sweep member's typed outcome and its sweep.json entry (docs/formats.md, section 6)."""

from pathlib import Path

from drumflow.sweep.run import MemberResult, MemberStatus


def test_member_entry_keeps_the_manifest_keys_and_order():
    kept = MemberResult(Path("d/rpm6/run00.h5"), MemberStatus.KEPT, "abc")
    assert kept.to_dict() == {"path": "d/rpm6/run00.h5", "status": "complete (kept)", "config_hash": "abc"}
    done = MemberResult(Path("r.h5"), MemberStatus.SIMULATED, "h", {"beads": 3})
    assert list(done.to_dict()) == ["path", "status", "summary", "config_hash"]
    assert done.to_dict()["status"] == "simulated"
