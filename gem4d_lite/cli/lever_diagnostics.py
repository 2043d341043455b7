"""`gem4d-lite levers` diagnostics beside its table: two rows paired clip by clip (`--pair`), the training
objective on held-out clips (`--heldout-loss`), and the instruction-swap test (`--swap-instruction`)."""

from __future__ import annotations

import json
from pathlib import Path

from gem4d_lite.cli.checks import CLIError, check_in_file, check_int, check_out_dir
from gem4d_lite.cli.output import command_line


def print_pair(path: Path, a: str, b: str) -> int:
    """`levers --pair`: row a minus row b of the levers result at ``path``, clip by clip."""
    from gem4d_lite.studies.levers import pair_rows

    check_in_file(path, "--pair (the levers result under OUT)")
    try:
        pair = pair_rows(json.loads(path.read_text()), a, b)
    except ValueError as error:
        raise CLIError(f"argument --pair: {error}") from None
    print(f"{a}\n  minus {b}, clip by clip (mean difference [95 % paired bootstrap interval]):")
    for grade, fmt in (("progress", "{:+.2f}"), ("final_error_px", "{:+.1f}")):
        for part, d in pair[grade].items():
            if not d["clips"]:
                print(f"  {part} {grade}: no clip graded in both rows")
                continue
            low, high = d["ci95"]
            print(f"  {part} {grade}: {fmt.format(d['difference'])} [{fmt.format(low)}, {fmt.format(high)}] "
                  f"({d['clips']} clips)")
    return 0


def heldout_loss(args) -> int:
    """`levers --heldout-loss`: the runs' training objective on training and validation clips, per snapshot."""
    from gem4d_lite.studies.heldout_loss import RESULT_NAME, heldout_losses
    from gem4d_lite.studies.lever_list import LEVERS, lever_name

    check_int("--episodes", args.episodes, 1)
    runs = [lever_name(r) if r in LEVERS else r for r in args.heldout_loss]
    missing = [r for r, name in zip(args.heldout_loss, runs) if not (Path(args.cache) / "runs" / name / "snapshots")
               .is_dir()]
    if missing:
        raise CLIError(f"argument --heldout-loss: no snapshots under {Path(args.cache) / 'runs'} for {missing} (a "
                       "lever title or a run folder name)")
    check_out_dir(args.out)
    heldout_losses(runs, args.episodes, args.cache, args.out, args.checkpoints, command=command_line(args),
                   progress=not args.no_progress)
    print((Path(args.out) / f"{RESULT_NAME}.md").read_text())
    print(f"wrote {Path(args.out) / RESULT_NAME}.md and .json")
    return 0


def swap_instruction(args) -> int:
    """`levers --swap-instruction`: does each model's gripper go for the object its instruction names?"""
    from gem4d_lite.checkpoints.loaders import checkpoint_dir
    from gem4d_lite.studies.instruction_swap import RESULT_NAME, instruction_swaps
    from gem4d_lite.studies.lever_list import LEVERS, lever_name

    check_int("--episodes", args.episodes, 1)
    checkpoints = Path(args.checkpoints) if args.checkpoints else checkpoint_dir()
    stems = {m: (Path(args.cache) / "levers" / lever_name(m) if m in LEVERS else checkpoints / m)
             for m in args.swap_instruction}
    missing = [m for m, stem in stems.items() if not stem.with_suffix(".json").exists()]
    if missing:
        raise CLIError(f"argument --swap-instruction: no checkpoint for {missing} (a trained lever's title, or a "
                       f"checkpoint name under {checkpoints})")
    check_out_dir(args.out)
    instruction_swaps(stems, args.episodes, args.cache, args.out, checkpoints, command=command_line(args),
                      progress=not args.no_progress)
    print((Path(args.out) / f"{RESULT_NAME}.md").read_text())
    print(f"wrote {Path(args.out) / RESULT_NAME}.md and .json")
    return 0
