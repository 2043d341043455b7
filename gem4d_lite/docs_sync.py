"""Copy the result tables into docs/results.md, so that no number in its tables is typed by hand.

Every embedded table sits between ``<!-- results/NAME.md -->`` and ``<!-- /results/NAME.md -->`` (NAME may
name a subfolder, e.g. ``results/h160/investigation.md``); this replaces what is between each pair of markers
by the current file, its headings demoted by two levels. README.md is synced the same way if it holds markers.

    python -m gem4d_lite.docs_sync [--check]   # --check: exit 1 if a target is out of date, write nothing
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from gem4d_lite.paths import REPO_ROOT as ROOT

TARGETS = ("docs/results.md", "README.md")
MARKER = re.compile(r"<!-- (results/[\w./-]+\.md) -->\n(.*?)<!-- /\1 -->", re.S)


def synced(text: str, root: Path) -> str:
    """``text`` with the text between every pair of markers replaced by the file it names (under ``root``)."""
    def replace(match: re.Match) -> str:
        path = root / match.group(1)
        if ".." in Path(match.group(1)).parts or not path.is_file():
            raise FileNotFoundError(f"marker names {match.group(1)}, which does not exist under {root}")
        body = re.sub(r"^#", "###", path.read_text().rstrip(), flags=re.M)  # its headings sit under the target's
        return f"<!-- {match.group(1)} -->\n{body}\n<!-- /{match.group(1)} -->"

    return MARKER.sub(replace, text)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only say whether the targets are up to date")
    args = parser.parse_args()
    stale = []
    for name in TARGETS:
        target = ROOT / name
        text = target.read_text()
        new = synced(text, ROOT)
        markers = [marker for marker, _ in MARKER.findall(text)]
        if new != text:
            stale.append(name)
            if not args.check:
                target.write_text(new)
        if markers and not args.check:
            print(f"{name}: synced {len(markers)} tables: {', '.join(markers)}")
    if args.check:
        print(f"out of date: {', '.join(stale)} (run python -m gem4d_lite.docs_sync)" if stale else "up to date")
        sys.exit(1 if stale else 0)


if __name__ == "__main__":
    main()
