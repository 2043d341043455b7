"""docs/demo.png from the output of `gem4d-lite demo` (its rollout.npz and report.json): what the demo shows.

    gem4d-lite demo --out demo_out/ && python scripts/make_demo_figure.py demo_out/
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure


ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("demo_dir", nargs="?", default="demo_out")
    parser.add_argument("--out", default=str(ROOT / "docs" / "demo.png"))
    args = parser.parse_args()
    folder = Path(args.demo_dir)
    data = np.load(folder / "rollout.npz")
    report = json.loads((folder / "report.json").read_text())
    truth, generated = data["true_rgb"], data["generated_rgb"]
    frames = truth.shape[0]
    fig = Figure(figsize=(1.25 * frames + 3.6, 3.2), layout="constrained")
    grid = fig.add_gridspec(2, frames + 3)
    for row, (label, clip) in enumerate((("truth", truth), (f"rollout ({report['variant']})", generated))):
        for f in range(frames):
            ax = fig.add_subplot(grid[row, f])
            ax.imshow(clip[f], interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if row == 0:
                ax.set_title(f"frame {f}", fontsize=7)
            if f == 0:
                ax.set_ylabel(label, fontsize=8)
    ax = fig.add_subplot(grid[:, frames:])
    expert = data["expert_world_T_ee"]
    ax.plot(expert[:, 0, 3] * 100, expert[:, 1, 3] * 100, "k-o", ms=3, label="expert EE path")
    if "aids_world_T_ee" in data:
        path = data["aids_world_T_ee"]
        ax.plot(path[:, 0, 3] * 100, path[:, 1, 3] * 100, "--o", ms=3, color="tab:orange",
                label="AIDS from the rollout")
    ax.set_xlabel("x (cm)")
    ax.set_ylabel("y (cm)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7)
    verdict = "success" if report["success"] else "failure"
    ax.set_title(f"replay: {verdict}; EE error {report['median_ee_translation_error_m'] * 100:.1f} cm", fontsize=8)
    fig.suptitle(f'gem4d-lite demo: "{report["instruction"]}" (held-out seed {report["seed"]}); rollout PSNR '
                 f'{report["rollout"]["psnr_db"]:.1f} dB', fontsize=9)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print("wrote", args.out)


if __name__ == "__main__":
    main()
