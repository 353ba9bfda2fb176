#!/usr/bin/env python3
"""Checks that no function in kernel/, integrators/ or soa/ is longer than a screen: every
function body (its opening brace to its closing brace, both lines counted) at most LIMIT lines
(docs/architecture.md). Exit 1 naming every function over the limit.

Usage: check_function_length.py [--limit N] [FILE ...]   (no files: the three folders)

How it reads C++: comments, string and character literals and preprocessor lines are blanked
first (so a brace in them is not counted); then the braces are matched. A brace at namespace or
class scope opens a function body when the text before it since the last `;`, `{` or `}` holds a
parameter list and is neither a class, namespace or enum head nor an initializer; lambdas and local
classes count as part of the function that holds them.
"""

import argparse
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
FOLDERS = ("kernel", "integrators", "soa")
SUFFIXES = {".hpp", ".cpp", ".h"}
LIMIT = 80
# Functions allowed over the limit for now, each with the reason; an entry that no longer
# applies fails the check, so that it is removed.
ALLOWED: dict[tuple[str, str], str] = {}
SCOPE_KEYWORDS = {"namespace", "class", "struct", "union", "enum", "extern"}


def blank_non_code(text: str) -> str:
    """The text with comments, literals and preprocessor lines replaced by spaces (newlines kept,
    so that line numbers stay)."""
    out = []
    i, n = 0, len(text)
    line_start = True  # only white space since the last newline
    while i < n:
        c = text[i]
        if c == "\n":
            out.append(c)
            line_start = True
            i += 1
            continue
        if line_start and c == "#":  # a preprocessor line, with its continuations
            while i < n and text[i] != "\n":
                if text[i] == "\\" and i + 1 < n and text[i + 1] == "\n":
                    out.append(" \n")
                    i += 2
                    continue
                out.append(" ")
                i += 1
            continue
        if not c.isspace():
            line_start = False
        if text.startswith("//", i):
            while i < n and text[i] != "\n":
                out.append(" ")
                i += 1
            continue
        if text.startswith("/*", i):
            end = text.find("*/", i + 2)
            end = n if end < 0 else end + 2
            out.append(re.sub(r"[^\n]", " ", text[i:end]))
            i = end
            continue
        raw = re.match(r'R"([^()\\\s]{0,16})\(', text[i:i + 20])
        if raw and (i == 0 or not (text[i - 1].isalnum() or text[i - 1] == "_")):
            close = text.find(")" + raw.group(1) + '"', i)
            end = n if close < 0 else close + len(raw.group(1)) + 2
            out.append(re.sub(r"[^\n]", " ", text[i:end]))
            i = end
            continue
        if c == "'" and is_digit_separator(text, i):
            out.append(c)
            i += 1
            continue
        if c in "\"'":
            j = i + 1
            while j < n and text[j] != c and text[j] != "\n":
                j += 2 if text[j] == "\\" else 1
            out.append(" " * (min(j + 1, n) - i))
            i = j + 1
            continue
        out.append(c)
        i += 1
    return "".join(out)


def is_digit_separator(text: str, i: int) -> bool:
    """Whether the quote at i separates digits of a number (1'000'000), not opens a literal."""
    j = i
    while j > 0 and (text[j - 1].isalnum() or text[j - 1] in "'."):
        j -= 1
    return j < i and text[j].isdigit()


def strip_templates(head: str) -> str:
    """The head without its leading `template <...>` clauses and access labels."""
    while True:
        head = re.sub(r"^\s*(public|private|protected)\s*:(?!:)", "", head).lstrip()
        if not head.startswith("template"):
            return head
        depth, k = 0, head.find("<")
        if k < 0:
            return head
        for k in range(k, len(head)):
            depth += {"<": 1, ">": -1}.get(head[k], 0)
            if depth == 0:
                break
        head = head[k + 1:]


def top_level(head: str) -> str:
    """The head with everything inside parentheses and brackets blanked."""
    out, depth = [], 0
    for c in head:
        if c in "([":
            depth += 1
            out.append(c if depth == 1 else " ")
        elif c in ")]":
            depth -= 1
            out.append(c if depth == 0 else " ")
        else:
            out.append(c if depth == 0 else " ")
    return "".join(out)


def classify(head: str) -> str:
    """What a brace at namespace or class scope opens, from the text before it: 'scope' (its
    contents are read for functions), 'function', 'member_init' (a brace initializer in a
    constructor's member list: the body comes after it) or 'other' (an initializer)."""
    head = strip_templates(head)
    words = re.findall(r"[A-Za-z_]\w*", head)
    if words and words[0] in SCOPE_KEYWORDS or words[:2] in (["inline", "namespace"], ["typedef", "struct"]):
        return "scope"
    flat = top_level(head)
    if "(" not in flat:
        return "other"
    if "=" in re.sub(r"operator\s*\S+?\s*\(", "(", flat) and "](" not in flat.replace(" ", ""):
        return "other"
    after_parameters = flat[flat.find(")") + 1:] if ")" in flat else ""
    if re.search(r"(?<!:):(?!:)", after_parameters) and re.search(r"[\w>]\s*$", head):
        return "member_init"
    return "function"


def function_name(head: str) -> str:
    """The (qualified) name before the parameter list."""
    flat = top_level(strip_templates(head))
    before = flat[:flat.find("(")] if "(" in flat else flat
    m = re.search(r"((?:[\w~]+\s*(?:<[^<>]*>)?\s*::\s*)*(?:operator\s*\S+|~?\w+))\s*$", before)
    return re.sub(r"\s+", "", m.group(1)) if m else "?"


def long_functions(text: str, limit: int):
    """(name, first line, length) of each function body in `text` longer than `limit` lines."""
    code = blank_non_code(text)
    found = []
    stack = []  # per open brace: its kind, and for a function its name and line
    head_start = 0
    line = 1
    for i, c in enumerate(code):
        if c == "\n":
            line += 1
            continue
        in_scope = all(kind == "scope" for kind, *_ in stack)
        if c == "{":
            if in_scope:
                head = code[head_start:i]
                kind = classify(head)
                stack.append((kind, function_name(head), line) if kind == "function" else (kind,))
                if kind != "member_init":  # the body's head goes on past a member's initializer
                    head_start = i + 1
            else:
                stack.append(("inner",))
        elif c == "}":
            if not stack:
                continue  # unbalanced (a brace split by the preprocessor): ignore it
            kind, *rest = stack.pop()
            if kind == "function":
                name, first = rest
                if line - first + 1 > limit:
                    found.append((name, first, line - first + 1))
            if kind != "member_init":
                head_start = i + 1
        elif c == ";" and in_scope:
            head_start = i + 1
    return found


def sources(paths):
    if paths:
        return [Path(p).resolve() for p in paths]
    return sorted(f for folder in FOLDERS for f in (REPO / folder).rglob("*") if f.suffix in SUFFIXES)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--limit", type=int, default=LIMIT)
    parser.add_argument("files", nargs="*")
    args = parser.parse_args()
    bad, allowed_seen = [], set()
    for source in sources(args.files):
        try:
            shown = str(source.relative_to(REPO))
        except ValueError:
            shown = str(source)
        for name, first, length in long_functions(source.read_text(), args.limit):
            key = (shown, name.split("::")[-1])
            if key in ALLOWED:
                allowed_seen.add(key)
                print(f"{shown}:{first}: {name} is {length} lines (allowed for now: {ALLOWED[key]})")
            else:
                bad.append(f"{shown}:{first}: {name} is {length} lines, over {args.limit}")
    if not args.files:
        for path, name in sorted(set(ALLOWED) - allowed_seen):
            bad.append(f"{path}: {name} is no longer over {args.limit} lines (or gone): remove its ALLOWED entry")
    for line in bad:
        print(line)
    print(f"{len(bad)} against the length rule" if bad else f"every function body is at most {args.limit} lines")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
