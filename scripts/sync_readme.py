"""Copy the result tables into README.md, so that no number in it is typed by hand.

Every embedded table sits between ``<!-- results/NAME.md -->`` and ``<!-- /results/NAME.md -->``;
this replaces what is between each pair of markers by the current ``results/NAME.md``.

    python scripts/sync_readme.py [--check]   # --check: exit 1 if README.md is out of date, write nothing
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MARKER = re.compile(r"<!-- (results/[\w.-]+\.md) -->\n(.*?)<!-- /\1 -->", re.S)


def synced(readme: str, root: Path) -> str:
    """``readme`` with the text between every pair of markers replaced by the file it names (under ``root``)."""
    def replace(match: re.Match) -> str:
        path = root / match.group(1)
        if not path.is_file():
            raise FileNotFoundError(f"README marker names {match.group(1)}, which does not exist under {root}")
        return f"<!-- {match.group(1)} -->\n{path.read_text().rstrip()}\n<!-- /{match.group(1)} -->"

    return MARKER.sub(replace, readme)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only say whether README.md is up to date")
    args = parser.parse_args()
    readme = ROOT / "README.md"
    text = readme.read_text()
    new = synced(text, ROOT)
    names = MARKER.findall(text)
    if args.check:
        print("README.md is up to date" if new == text else "README.md differs from results/: run scripts/sync_readme.py")
        sys.exit(0 if new == text else 1)
    readme.write_text(new)
    print(f"synced {len(names)} tables: {', '.join(name for name, _ in names)}")


if __name__ == "__main__":
    main()
