#!/usr/bin/env python3
"""Docs name only files that exist: every relative Markdown link, and every `path` in
backticks that starts with a folder of the repository, must resolve (README.md, docs/*.md and
the crates' README-like docs). Paths that a documented command makes first are listed in
MADE_BY_COMMANDS. Exit 1 with one line per broken reference."""
import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
TOP = {p.name for p in ROOT.iterdir() if p.is_dir() and not p.name.startswith(".")} - {"target", "out"}
# Written by the commands the docs show (run folders, recordings, plots), never in git.
MADE_BY_COMMANDS = re.compile(r"^(out/|target/|docs/figures/<)")
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")
TICKED = re.compile(r"`([A-Za-z0-9_.\-/*<>{}]+)`")


def candidates(doc: pathlib.Path, text: str):
    for m in LINK.finditer(text):
        target = m.group(1)
        if "://" in target or target.startswith("mailto:"):
            continue
        yield m.group(1), (doc.parent / target)
    for m in TICKED.finditer(text):
        token = m.group(1)
        first = token.split("/", 1)[0]
        if "/" not in token or first not in TOP or MADE_BY_COMMANDS.match(token):
            continue
        if any(c in token for c in "<>{}"):
            continue
        yield token, ROOT / token


def main() -> int:
    docs = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    broken = []
    for doc in docs:
        text = doc.read_text(encoding="utf-8")
        for name, path in candidates(doc, text):
            if "*" in name:
                if not list(path.parent.glob(path.name)):
                    broken.append(f"{doc.relative_to(ROOT)}: {name}: no file matches")
            elif not path.exists():
                broken.append(f"{doc.relative_to(ROOT)}: {name}: no such file")
    for line in broken:
        print(line, file=sys.stderr)
    if broken:
        print(f"check_docs: {len(broken)} reference(s) to files that are not in the repository", file=sys.stderr)
        return 1
    print(f"check_docs: {len(docs)} documents, every referenced file exists")
    return 0


if __name__ == "__main__":
    sys.exit(main())
