"""Generated blocks in the docs: each benchmark command rewrites the text between its own markers, so README
and docs/ quote the same figures, each with the command, date and load average that produced them."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
README = REPO / "README.md"
SPEED_DOC = REPO / "docs" / "speed.md"


def replace_block(path: Path, lines: Sequence[str], tool: str, block: str = "") -> None:
    """Replace the text between `<!-- tool[:block]:begin -->` and `<!-- tool[:block]:end -->` in path (the
    markers are appended when missing)."""
    tag = f":{block}" if block else ""
    begin, end = f"<!-- {tool}{tag}:begin -->", f"<!-- {tool}{tag}:end -->"
    text = path.read_text() if path.exists() else f"# {path.stem}\n"
    if begin not in text:
        text = text.rstrip("\n") + f"\n\n{begin}\n{end}\n"
    head, _, rest = text.partition(begin)
    _, _, tail = rest.partition(end)
    path.write_text(head + begin + "\n" + "\n".join(lines) + "\n" + end + tail)
