"""The loss lab's cached sweep (studies/loss_lab_sweep.py): every widget setting is in the shipped file."""

from gem4d_lite.eval.loss_lab import LabConfig
from gem4d_lite.studies import loss_lab_sweep


def test_the_shipped_sweep_covers_the_widget_defaults_and_is_small():
    path = loss_lab_sweep.DEFAULT_PATH
    assert path.stat().st_size < 1_000_000
    cache = loss_lab_sweep.load(path)
    assert set(cache["settings"]) == {loss_lab_sweep.key(c) for c in loss_lab_sweep.sweep_configs()}
    assert loss_lab_sweep.lookup(cache, LabConfig()) is not None
