"""The instruction parser understands every template the world emits, and nothing else."""

from __future__ import annotations

import itertools

import pytest

from gem4d_lite.aids.instruction import COLORS, ParsedInstruction, parse_instruction, understood_forms
from gem4d_lite.world.tasks import TASKS, TEMPLATES

EXPECTED_KINDS = {  # task -> (object kind, place kind)
    "reach_target": ("target", None),
    "pick_up_block": ("block", None),
    "slide_block_to_target": ("block", "target"),
    "put_block_in_bin": ("block", "bin"),
}


def test_every_task_has_templates_and_known_kinds():
    assert set(TEMPLATES) == set(EXPECTED_KINDS) == set(TASKS)
    assert len(understood_forms()) == sum(len(t) for t in TEMPLATES.values())


@pytest.mark.parametrize("task", TASKS)
def test_every_template_and_color_parses_to_the_right_fields(task):
    object_kind, place_kind = EXPECTED_KINDS[task]
    count = 0
    for template in TEMPLATES[task]:
        for color, target_color in itertools.product(COLORS, COLORS):
            text = template.format(color=color, target_color=target_color)
            parsed = parse_instruction(text)
            place_color = target_color if place_kind == "target" else None
            assert parsed == ParsedInstruction(task, color, object_kind, place_color, place_kind), text
            count += 1
    assert count == len(TEMPLATES[task]) * len(COLORS) ** 2


def test_world_names_match_the_episode_roles(episodes_by_task):
    for task, episode in episodes_by_task.items():
        parsed = parse_instruction(episode.instruction)
        assert parsed.task == task
        roles = episode.task_objects
        assert parsed.object_name == roles.get("block", roles.get("target"))
        if task == "slide_block_to_target":
            assert parsed.place_name == roles["target"]
        elif task == "put_block_in_bin":
            assert parsed.place_name == "bin"
        else:
            assert parsed.place_name is None


@pytest.mark.parametrize("text", ["Pick up the RED block.", "  lift   the green  block ", "Reach the blue target!"])
def test_case_spaces_and_final_punctuation_are_ignored(text):
    parsed = parse_instruction(text)
    assert parsed.color in COLORS


@pytest.mark.parametrize("text", ["", "make me a sandwich", "pick up the purple block", "pick up the red cup",
                                  "slide the red block to the target", "pick up the red block and dance",
                                  "put the red block in the bin please", "red block"])
def test_unparseable_text_raises_and_lists_what_is_understood(text):
    with pytest.raises(ValueError) as err:
        parse_instruction(text)
    message = str(err.value)
    assert repr(text) in message
    assert "pick up the {color} block" in message and "red" in message


def test_non_string_raises():
    with pytest.raises(ValueError, match="must be a string"):
        parse_instruction(None)
