"""AIDS with chosen thresholds and faults (eval/aids_study.py): `extract_with` returns numbers consistent with its
report, its thresholds and faults really change what the gate and the fallback do, and the fault study's summary
says what its table holds."""

import numpy as np
import pytest

from gem4d_lite.eval.aids_study import describe, extract_with, fault_table_summary


@pytest.fixture(scope="module")
def collapsed(episode):
    return extract_with(episode, fault="collapse")


def test_extract_with_numbers_agree_with_its_report(clean, episode):
    report, result = clean["report"], clean["result"]
    assert clean["status"] == result.status == "ok" and clean["success"] == report.success
    assert clean["median_translation_error_m"] == pytest.approx(np.nanmedian(report.translation_error))
    assert clean["median_rotation_error_deg"] == pytest.approx(np.degrees(np.nanmedian(report.rotation_error)))
    assert clean["median_translation_error_m"] < 0.01  # a clean clip: millimeters
    assert clean["reground_frames"] == [e.frame for e in result.gate.events if e.kind == "re-ground"]
    assert clean["reanchor_frames"] == [e.frame for e in result.gate.events if e.kind == "re-anchor"]
    assert clean["fallback_frames"] == [t for t, s in enumerate(result.recovered.source) if s != "registration"]
    assert clean["events"] == result.events and clean["num_frames"] == episode.num_frames
    registered = [t for t in range(1, episode.num_frames) if result.estimates[t].ok]
    expected = [t for t in registered if 0.5 <= result.kappa[t] < 0.9]
    assert clean["checked_frames"] == expected
    assert clean["floor_frames"] == [t for t in registered if result.kappa[t] < 0.5] == []  # clean fits score ~0.86
    assert result.config is clean["config"] and result.config.pose.kappa_floor == 0.5
    assert "success: True" in describe(clean)


def test_extract_with_applies_the_thresholds(episode, clean):
    cfg = extract_with(episode, tau=0.2, delta=1.0, kappa_star=0.0, eps_t=0.1, eps_R=0.5)
    assert (cfg["config"].gate.tau, cfg["config"].gate.delta) == (0.2, 1.0)
    assert (cfg["config"].pose.kappa_star, cfg["config"].pose.eps_t, cfg["config"].pose.eps_R) == (0.0, 0.1, 0.5)
    assert cfg["reground_frames"] == []  # ds_t >= -1 always: delta = 1 switches re-grounding off
    assert cfg["checked_frames"] == [] and cfg["fallback_frames"] == []  # kappa >= 0: nothing is checked
    result = cfg["result"]
    assert all(e.retention < 0.2 for e in result.gate.events if e.kind == "re-anchor")
    assert clean["reground_frames"], "the default gate re-grounds on this clip"


def test_a_collapse_changes_the_events_at_the_fake_frame(clean, collapsed):
    fake = int(np.nonzero(collapsed["clip"].source_frame < 0)[0][0])
    assert collapsed["events"] != clean["events"]
    assert fake in collapsed["reground_frames"]  # the collapse drops s_t: the gate re-grounds there
    # s_t is kept as measured, before the gate acted: the event carries the stored value
    event = next(e for e in collapsed["gate_events"] if e.frame == fake)
    assert event.retention == collapsed["result"].gate.retention[fake] < clean["result"].gate.retention[fake]
    assert collapsed["result"].kappa[fake] < clean["result"].kappa[fake] - 0.2  # the fake frame registers badly
    # every frame is scored: the fake against the frame it was faked from (aids.faults: truth_frame)
    assert collapsed["clip"].truth_frame[fake] == fake and np.isfinite(collapsed["report"].translation_error).all()


def test_the_kappa_floor_rejects_a_fit_the_jump_test_lets_through(episode):
    """Fault seed 1 puts the fake frame (frame 4) where its registration scores ~0.31 but lands within
    eps_t = 0.3 m and eps_R = 1 rad of the previous pose, so only the floor rejects it (the seed comes from a scan
    of fault seeds on the current camera; on others the fake pose also fails the jump test)."""
    floored = extract_with(episode, fault="collapse", fault_seed=1)
    fake = int(np.nonzero(floored["clip"].source_frame < 0)[0][0])
    result = floored["result"]
    assert result.kappa[fake] < 0.5
    assert floored["floor_frames"] == [fake] and fake in floored["fallback_frames"]
    assert fake not in floored["checked_frames"]  # rejected before any jump is measured
    assert "floor" in result.recovered.reasons[fake]
    no_floor = extract_with(episode, fault="collapse", fault_seed=1, kappa_floor=0.0)
    assert no_floor["config"].pose.kappa_floor == 0.0 and no_floor["floor_frames"] == []
    assert no_floor["result"].kappa[fake] == pytest.approx(result.kappa[fake])  # the same registration
    assert fake in no_floor["checked_frames"] and fake not in no_floor["fallback_frames"]


def test_extract_with_rejects_unknown_variants_and_drops_frames(episode):
    with pytest.raises(ValueError, match="variant"):
        extract_with(episode, variant="no brain")
    dropped = extract_with(episode, fault="drop", variant="no fallback")
    assert dropped["num_frames"] == episode.num_frames - 1 == len(dropped["result"].gate.retention)
    assert dropped["checked_frames"] == []  # the fallback is off: no temporal check


def test_fault_table_summary_says_what_the_table_holds():
    def cell(rate):
        return {"episodes": 4, "success_rate": rate}
    table = {"full": {"none": cell(1.0), "collapse": cell(0.75)},
             "no gate": {"none": cell(0.25), "collapse": cell(0.0)},
             "no fallback": {"none": cell(1.0), "collapse": cell(0.5)}}
    text = fault_table_summary(table)
    assert "'no gate' vs 'full': none 25% vs 100%, collapse 0% vs 75%" in text
    assert "already loses 75% on clean clips" in text
    assert ("'no fallback' vs 'full': none 100% vs 100%, collapse 50% vs 75%; on clean clips it does as well, "
            "so its deficits (collapse) come with the faults") in text
    assert "one episode moves a rate by 25%" in text
    table["no fallback"]["collapse"] = cell(0.75)
    assert "does as well as 'full' in every column" in fault_table_summary(table)
