"""Every AIDS threshold is a field of `AIDSConfig` (aids/config.py), and the values are those the pipeline shipped with."""

import ast
from pathlib import Path

import gem4d_lite.aids
from gem4d_lite.aids.config import AIDSConfig

AIDS = Path(gem4d_lite.aids.__file__).parent

# module-level names of the other aids modules bound to numbers that are not thresholds
NOT_THRESHOLDS = {("trajectory.py", "OPEN"), ("trajectory.py", "CLOSED")}  # the gripper's commands, meters


def _is_number_literal(node: ast.AST) -> bool:
    """A number written out: 0.5, -1e-3, 1 << 16, (0.0, 0.05), [1, 2] (no names, no calls)."""
    if isinstance(node, ast.Constant):
        return type(node.value) in (int, float)
    if isinstance(node, ast.UnaryOp):
        return _is_number_literal(node.operand)
    if isinstance(node, ast.BinOp):
        return _is_number_literal(node.left) and _is_number_literal(node.right)
    if isinstance(node, (ast.Tuple, ast.List)):
        return bool(node.elts) and all(_is_number_literal(e) for e in node.elts)
    return False


def _numeric_module_constants(path: Path) -> list[str]:
    """UPPERCASE module-level names bound to numbers written out (a tuple target takes a tuple's elements)."""
    found = []
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Assign):
            targets, value = node.targets, node.value
        elif isinstance(node, ast.AnnAssign) and node.value is not None:
            targets, value = [node.target], node.value
        else:
            continue
        for target in targets:
            pairs = [(target, value)]
            if isinstance(target, ast.Tuple) and isinstance(value, ast.Tuple) and len(target.elts) == len(value.elts):
                pairs = list(zip(target.elts, value.elts))
            found += [t.id for t, v in pairs
                      if isinstance(t, ast.Name) and t.id.lstrip("_").isupper() and _is_number_literal(v)]
    return found


def test_no_aids_module_but_config_defines_a_numeric_constant():
    offenders = [(path.name, name) for path in sorted(AIDS.glob("*.py")) if path.name != "config.py"
                 for name in _numeric_module_constants(path) if (path.name, name) not in NOT_THRESHOLDS]
    assert offenders == [], f"thresholds outside aids/config.py: {offenders}"


def test_the_check_sees_a_module_constant(tmp_path):
    source = tmp_path / "m.py"
    source.write_text("X = 1\nY: float = 0.5\nA, B = 0.1, 0.2\nNAMES = ('a', 'b')\nlower = 3\nZ = (0.0, -1e-3)\n"
                      "BITS = 1 << 16\nHUE = int(f(rgb)[0])\n_PRIVATE = 0.25\n")
    assert _numeric_module_constants(source) == ["X", "Y", "A", "B", "Z", "BITS", "_PRIVATE"]


def test_the_former_module_constants_keep_their_values():
    config = AIDSConfig()
    assert config.tracker.reliable_confidence == 0.5  # was RELIABLE_CONFIDENCE, twice
    assert config.pose.openings == (0.0, 0.05, 0.075)  # ee_pose.DEFAULT_OPENINGS
    assert config.pose.ee_depth_band == 0.05  # pipeline.EE_DEPTH_BAND
    assert config.camera_pose.background_tracks == 48  # pipeline.BACKGROUND_TRACKS
    assert config.trajectory.smoothing_subdivisions == 2  # pipeline.SMOOTHING_SUBDIVISIONS
    assert config.trajectory.pregrasp_height == 0.08  # trajectory.PREGRASP_HEIGHT
    assert (config.ik.pos_tolerance, config.ik.rot_tolerance) == (1e-3, 1e-2)  # ik.POS_TOLERANCE, ROT_TOLERANCE
    assert (config.ik.retries, config.ik.random_seeds) == (2, 24)
    assert (config.pose.distinct_translation, config.pose.distinct_rotation) == (0.01, 0.25)
    assert config.trajectory.release_tie == 0.01


def test_with_changes_the_new_sub_configs():
    changed = AIDSConfig().with_(ik={"retries": 0}, trajectory={"smoothing_subdivisions": 3})
    assert changed.ik.retries == 0 and changed.trajectory.smoothing_subdivisions == 3
    assert changed.to_dict()["ik"]["pos_tolerance"] == 1e-3
