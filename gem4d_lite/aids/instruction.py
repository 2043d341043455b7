"""Instruction parsing: the language half of the Qwen-VL grounding stand-in.

The paper asks a vision-language model which object the instruction names. The toy world's
instructions come from a small set of templates (`world.tasks.TEMPLATES`), so a parser built
from those same templates understands every instruction the world can emit, and nothing else:

    "slide the red block to the blue target"
    -> ParsedInstruction(task="slide_block_to_target", color="red", object_kind="block",
                         place_color="blue", place_kind="target")

Matching ignores case, repeated spaces and a trailing period. Text that fits no template
raises ValueError naming the text and listing the forms that are understood.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from gem4d_lite.world.assets import PALETTE
from gem4d_lite.world.tasks import TEMPLATES

COLORS: tuple[str, ...] = tuple(PALETTE)

# What each task manipulates (the "target" object of AIDS) and where it goes (the "place").
_TASK_OBJECTS: dict[str, tuple[str, str | None]] = {
    "reach_target": ("target", None),
    "pick_up_block": ("block", None),
    "slide_block_to_target": ("block", "target"),
    "put_block_in_bin": ("block", "bin"),
}


@dataclass(frozen=True)
class ParsedInstruction:
    """What an instruction asks for, in the world's vocabulary.

    task: a world task name (`world.tasks.TASKS`); color / object_kind: the object to act on
    ("red", "block"); place_color / place_kind: where it goes ("blue", "target" for a slide;
    None, "bin" for a put; both None when the task has no place).
    """

    task: str
    color: str
    object_kind: str
    place_color: str | None = None
    place_kind: str | None = None

    @property
    def object_name(self) -> str:
        """The world's name of the object acted on, e.g. "red_block" (as in Episode.task_objects)."""
        return f"{self.color}_{self.object_kind}"

    @property
    def place_name(self) -> str | None:
        """The world's name of the place object ("blue_target", "bin"), None when there is none."""
        if self.place_kind is None:
            return None
        return self.place_kind if self.place_color is None else f"{self.place_color}_{self.place_kind}"


def _template_regex(template: str) -> re.Pattern:
    """A template such as "slide the {color} block to the {target_color} target" as a full-match regex."""
    color_group = "|".join(COLORS)
    parts = re.split(r"(\{\w+\})", template)
    pattern = ""
    for part in parts:
        if part.startswith("{") and part.endswith("}"):
            pattern += f"(?P<{part[1:-1]}>{color_group})"
        else:
            pattern += r"\s+".join(re.escape(word) for word in part.split(" "))
    return re.compile(pattern)


_PATTERNS: list[tuple[str, str, re.Pattern]] = [
    (task, template, _template_regex(template)) for task, templates in TEMPLATES.items() for template in templates
]


def _normalize(text: str) -> str:
    return " ".join(text.strip().lower().split()).rstrip(".!").strip()


def understood_forms() -> list[str]:
    """Every instruction form the parser understands, e.g. "pick up the {color} block"."""
    return [template for _, template, _ in _PATTERNS]


def parse_instruction(text: str) -> ParsedInstruction:
    """Parse an instruction of the toy world into a ParsedInstruction; raises ValueError if it fits no template."""
    if not isinstance(text, str):
        raise ValueError(f"instruction must be a string, got {type(text).__name__}")
    normalized = _normalize(text)
    for task, _, pattern in _PATTERNS:
        match = pattern.fullmatch(normalized)
        if match is None:
            continue
        object_kind, place_kind = _TASK_OBJECTS[task]
        fields = match.groupdict()
        place_color = fields.get("target_color") if place_kind == "target" else None
        return ParsedInstruction(task, fields["color"], object_kind, place_color, place_kind)
    forms = "; ".join(f'"{form}"' for form in understood_forms())
    raise ValueError(f"cannot parse instruction {text!r}: understood forms are {forms} "
                     f"with colors {', '.join(COLORS)}")
