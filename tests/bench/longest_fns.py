"""Lines per crate and the longest functions of the workspace's Rust code.

    python3 tests/bench/longest_fns.py [--top N]

A function runs from its `fn` line to the brace that closes its body
(found by counting braces outside strings, chars and comments); tests and
benches count apart from the library code.
"""

import argparse
import pathlib
import re

FN = re.compile(r"^\s*(pub(\([a-z]+\))?\s+)?(const\s+)?(async\s+)?(unsafe\s+)?(extern\s+\"C\"\s+)?fn\s+(\w+)")


def strip(line):
    """The line without string/char literals and comments (rough, enough for braces)."""
    line = re.sub(r'"(\\.|[^"\\])*"', '""', line)
    line = re.sub(r"'(\\.|[^'\\])'", "''", line)
    return line.split("//")[0]


def functions(path):
    lines = path.read_text().splitlines()
    i = 0
    while i < len(lines):
        m = FN.match(lines[i])
        if not m:
            i += 1
            continue
        depth, opened, j = 0, False, i
        while j < len(lines):
            s = strip(lines[j])
            if not opened and ";" in s and "{" not in s:
                break  # a declaration without a body
            for ch in s:
                if ch == "{":
                    depth += 1
                    opened = True
                elif ch == "}":
                    depth -= 1
            if opened and depth <= 0:
                yield m.group(7), i + 1, j - i + 1
                break
            j += 1
        i += 1


def crate_of(path, root):
    return path.relative_to(root).parts[0]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--top", type=int, default=10)
    ap.add_argument("--root", default=".")
    args = ap.parse_args()
    root = pathlib.Path(args.root).resolve()
    files = [
        p
        for p in root.rglob("*.rs")
        if not {"target", ".venv", "fuzz"} & set(p.relative_to(root).parts) or "fuzz_targets" in p.parts
    ]
    per_crate = {}
    found = []
    for p in files:
        rel = p.relative_to(root)
        kind = "test" if {"tests", "benches"} & set(rel.parts) else "src"
        c = per_crate.setdefault(crate_of(p, root), {"src": 0, "test": 0})
        c[kind] += len(p.read_text().splitlines())
        if kind == "src":
            for name, line, n in functions(p):
                found.append((n, f"{rel}:{line}", name))
    print("lines per crate (library and binaries / tests and benches):")
    for crate, c in sorted(per_crate.items()):
        print(f"  {crate:<8} {c['src']:>6} / {c['test']:>6}")
    print(f"longest functions outside tests (top {args.top}):")
    for n, where, name in sorted(found, reverse=True)[: args.top]:
        print(f"  {n:>4} {name:<28} {where}")


if __name__ == "__main__":
    main()
