"""The four tasks: layouts, instructions, the scripted expert's key poses and success tests.

Each task samples a layout and a `TaskSpec` (which objects the instruction names), lists
end-effector keyframes for the scripted expert, and judges a simulator state with
`success(state, spec)`. Key poses are top-down grasps: EE z pointing down, the closing axis
(EE y) along a block face.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gem4d_lite.geometry.se3 import invert_pose, make_pose
from gem4d_lite.world import assets
from gem4d_lite.world.scene import Layout, LayoutSampler
from gem4d_lite.world.simulator import PUSHER_RADIUS, SimState

OPEN, CLOSED = 0.075, 0.0

TEMPLATES: dict[str, tuple[str, ...]] = {
    "reach_target": ("reach the {color} target", "move the gripper to the {color} target",
                     "touch the {color} target"),
    "pick_up_block": ("pick up the {color} block", "lift the {color} block", "grab the {color} block"),
    "slide_block_to_target": ("slide the {color} block to the {target_color} target",
                              "push the {color} block onto the {target_color} target"),
    "put_block_in_bin": ("put the {color} block in the bin", "drop the {color} block into the bin"),
}
TASKS = tuple(TEMPLATES)


@dataclass
class TaskSpec:
    """What the instruction asks: the task, its text and the objects it names."""

    task: str
    instruction: str
    objects: dict[str, str] = field(default_factory=dict)  # role -> object name


@dataclass
class Keyframe:
    """A key pose of the expert: at `time` in [0, 1] the EE is at world_T_ee with `opening`."""

    time: float
    world_T_ee: np.ndarray
    opening: float


def top_down(xyz, yaw: float = 0.0) -> np.ndarray:
    """world_T_ee with the approach axis pointing down and the closing axis at angle `yaw` from world x."""
    y_axis = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    z_axis = np.array([0.0, 0.0, -1.0])
    return make_pose(np.stack([np.cross(y_axis, z_axis), y_axis, z_axis], -1), xyz)


def grasp_yaw(block_pose: np.ndarray) -> float:
    """Closing-axis yaw along a block face, the one closest to 0 (blocks are 4-fold symmetric)."""
    yaw = np.arctan2(block_pose[1, 0], block_pose[0, 0])
    return float((yaw + np.pi / 4) % (np.pi / 2) - np.pi / 4)


def _center(obj_pose: np.ndarray, height: float) -> np.ndarray:
    return obj_pose[:3, 3] + np.array([0.0, 0.0, height])


def _distractors(sampler: LayoutSampler, rng: np.random.Generator, used: set[str], blocks: int, targets: int,
                 cup_p: float, bin_p: float) -> None:
    """Add objects the instruction does not name; one that finds no free spot is left out."""
    colors = list(assets.PALETTE)
    wanted = []
    if rng.random() < bin_p and not sampler.layout().of_kind("bin"):
        wanted.append(("bin", "bin", "bin"))
    for kind, count in (("target", targets), ("block", blocks)):
        for _ in range(count):
            free = [c for c in colors if f"{c}_{kind}" not in used]
            color = free[rng.integers(len(free))]
            used.add(f"{color}_{kind}")
            wanted.append((kind, color, None))
    if rng.random() < cup_p:
        wanted.append(("cup", "cup", "cup"))
    for kind, color, name in wanted:
        try:
            sampler.place(kind, color, name=name, tries=50)
        except RuntimeError:
            pass


def _pick_color(rng: np.random.Generator) -> str:
    colors = list(assets.PALETTE)
    return colors[rng.integers(len(colors))]


class Task:
    """Interface of a task; subclasses fill in the three methods."""

    name: str

    def sample(self, rng: np.random.Generator) -> tuple[Layout, TaskSpec]:
        raise NotImplementedError

    def keyframes(self, layout: Layout, spec: TaskSpec, start: np.ndarray) -> list[Keyframe]:
        raise NotImplementedError

    def success(self, state: SimState, spec: TaskSpec) -> bool:
        raise NotImplementedError

    def instruction(self, rng: np.random.Generator, **names) -> str:
        templates = TEMPLATES[self.name]
        return templates[rng.integers(len(templates))].format(**names)


class ReachTarget(Task):
    name = "reach_target"

    def sample(self, rng):
        sampler = LayoutSampler(rng)
        color = _pick_color(rng)
        target = sampler.place("target", color)
        _distractors(sampler, rng, {target.name}, blocks=int(rng.integers(1, 3)), targets=int(rng.integers(0, 2)),
                     cup_p=0.4, bin_p=0.3)
        return sampler.layout(), TaskSpec(self.name, self.instruction(rng, color=color), {"target": target.name})

    def keyframes(self, layout, spec, start):
        center = layout.by_name(spec.objects["target"]).pose[:3, 3]
        return [Keyframe(0.0, start, OPEN), Keyframe(0.6, top_down(center + [0, 0, 0.10]), OPEN),
                Keyframe(1.0, top_down(center + [0, 0, 0.035]), OPEN)]

    def success(self, state, spec):
        target = state.object_poses[spec.objects["target"]]
        ee = state.world_T_ee[:3, 3]
        return bool(np.linalg.norm(ee[:2] - target[:2, 3]) < 0.03 and ee[2] < 0.06)


class PickUpBlock(Task):
    name = "pick_up_block"

    def sample(self, rng):
        sampler = LayoutSampler(rng, clearance=0.05)
        if rng.random() < 0.3:
            sampler.place("bin", "bin", name="bin")
        color = _pick_color(rng)
        block = sampler.place("block", color)
        _distractors(sampler, rng, {block.name}, blocks=int(rng.integers(1, 3)), targets=int(rng.integers(0, 2)),
                     cup_p=0.4, bin_p=0.0)
        return sampler.layout(), TaskSpec(self.name, self.instruction(rng, color=color), {"block": block.name})

    def keyframes(self, layout, spec, start):
        pose = layout.by_name(spec.objects["block"]).pose
        center, yaw = _center(pose, assets.BLOCK_SIZE / 2), grasp_yaw(pose)
        return [Keyframe(0.0, start, OPEN), Keyframe(0.3, top_down(center + [0, 0, 0.10], yaw), OPEN),
                Keyframe(0.5, top_down(center, yaw), OPEN), Keyframe(0.625, top_down(center, yaw), CLOSED),
                Keyframe(1.0, top_down(center + [0, 0, 0.14], yaw), CLOSED)]

    def success(self, state, spec):
        name = spec.objects["block"]
        return bool(state.held == name and state.object_poses[name][2, 3] > 0.06)


class SlideBlockToTarget(Task):
    name = "slide_block_to_target"
    push_height = 0.02

    def sample(self, rng):
        for _ in range(50):
            sampler = LayoutSampler(rng, clearance=0.03)
            color, target_color = rng.choice(list(assets.PALETTE), size=2, replace=True)
            target = sampler.place("target", str(target_color))
            block = sampler.place("block", str(color))
            distance = np.linalg.norm(block.xy - target.xy)
            if 0.08 <= distance <= 0.22:
                break
        else:
            raise RuntimeError("could not sample a block-target pair at a pushable distance")
        start, end = self._push_line(block.pose, target.pose)
        _distractors(sampler, rng, {block.name, target.name}, blocks=int(rng.integers(0, 2)),
                     targets=int(rng.integers(0, 2)), cup_p=0.3, bin_p=0.2)
        layout = sampler.layout()
        for obj in layout.objects:  # the push corridor must be free
            if obj.name in (block.name, target.name):
                continue
            if _segment_distance(obj.xy, start[:2], end[:2]) < 0.045 + 0.5 * assets.BLOCK_SIZE + 0.02:
                raise RuntimeError(f"{obj.name} blocks the push corridor")
        spec = TaskSpec(self.name, self.instruction(rng, color=color, target_color=target_color),
                        {"block": block.name, "target": target.name})
        return layout, spec

    @staticmethod
    def _push_line(block_pose, target_pose):
        direction = target_pose[:2, 3] - block_pose[:2, 3]
        direction /= np.linalg.norm(direction)
        reach = PUSHER_RADIUS + assets.BLOCK_SIZE / 2
        start = block_pose[:2, 3] - direction * (reach + 0.03)
        end = target_pose[:2, 3] - direction * reach
        return start, end

    def keyframes(self, layout, spec, start):
        block = layout.by_name(spec.objects["block"]).pose
        target = layout.by_name(spec.objects["target"]).pose
        a, b = self._push_line(block, target)
        h = self.push_height
        return [Keyframe(0.0, start, OPEN), Keyframe(0.25, top_down([*a, 0.10]), CLOSED),
                Keyframe(0.4, top_down([*a, h]), CLOSED), Keyframe(0.85, top_down([*b, h]), CLOSED),
                Keyframe(1.0, top_down([*b, 0.10]), CLOSED)]

    def success(self, state, spec):
        block = state.object_poses[spec.objects["block"]]
        target = state.object_poses[spec.objects["target"]]
        return bool(np.linalg.norm(block[:2, 3] - target[:2, 3]) < 0.03 and state.held is None)


class PutBlockInBin(Task):
    name = "put_block_in_bin"

    def sample(self, rng):
        sampler = LayoutSampler(rng, clearance=0.05)
        sampler.place("bin", "bin", name="bin")
        color = _pick_color(rng)
        block = sampler.place("block", color)
        _distractors(sampler, rng, {block.name}, blocks=int(rng.integers(0, 3)), targets=int(rng.integers(0, 2)),
                     cup_p=0.3, bin_p=0.0)
        return sampler.layout(), TaskSpec(self.name, self.instruction(rng, color=color), {"block": block.name})

    def keyframes(self, layout, spec, start):
        pose = layout.by_name(spec.objects["block"]).pose
        bin_top = layout.by_name("bin").pose[:3, 3] + [0, 0, 0.16]
        center, yaw = _center(pose, assets.BLOCK_SIZE / 2), grasp_yaw(pose)
        return [Keyframe(0.0, start, OPEN), Keyframe(0.15, top_down(center + [0, 0, 0.10], yaw), OPEN),
                Keyframe(0.3, top_down(center, yaw), OPEN), Keyframe(0.4, top_down(center, yaw), CLOSED),
                Keyframe(0.55, top_down(center + [0, 0, 0.13], yaw), CLOSED),
                Keyframe(0.8, top_down(bin_top, yaw), CLOSED), Keyframe(0.9, top_down(bin_top, yaw), OPEN),
                Keyframe(1.0, top_down(bin_top + [0, 0, 0.05], yaw), OPEN)]

    def success(self, state, spec):
        name = spec.objects["block"]
        block, bin_pose = state.object_poses[name], state.object_poses["bin"]
        local = invert_pose(bin_pose) @ np.append(block[:3, 3], 1.0)
        inside = max(abs(local[0]), abs(local[1])) < assets.BIN_INNER / 2
        return bool(state.held is None and inside and abs(local[2] - assets.support_height("bin")) < 1e-6)


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    s = np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + s * ab)))


REGISTRY: dict[str, Task] = {t.name: t for t in (ReachTarget(), PickUpBlock(), SlideBlockToTarget(), PutBlockInBin())}


def get_task(name: str) -> Task:
    """The task object for a name; raises ValueError listing the known tasks."""
    if name not in REGISTRY:
        raise ValueError(f"unknown task {name!r}; known tasks: {', '.join(TASKS)}")
    return REGISTRY[name]
