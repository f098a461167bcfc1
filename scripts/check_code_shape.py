#!/usr/bin/env python3
"""The code-shape limits of issue 56, checked over the workspace's Rust files:
no file over 800 lines, no function over 150 lines, and no import cycle between the
files (modules) of a crate or between crates. Exits 1 and lists what breaks a limit.

Functions are found by their `fn` line and measured to the matching closing brace
(braces in strings, chars and comments skipped). Module edges are the `crate::a::…`
(and `super::…`) paths each file names; crate edges come from the Cargo.toml files."""
import os, re, sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MAX_FILE, MAX_FN = 800, 150


def rust_files():
    for top in ("src", "crates", "tests"):
        for d, _, files in os.walk(os.path.join(ROOT, top)):
            if "/target" in d:
                continue
            for f in files:
                if f.endswith(".rs"):
                    yield os.path.join(d, f)


def code_only(text):
    """The text with comments, strings and char literals blanked (newlines kept)."""
    out, i, n = [], 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            out.append(" " * (j - i)); i = j
        elif text.startswith("/*", i):
            j = text.find("*/", i + 2)
            j = n if j < 0 else j + 2
            out.append(re.sub(r"[^\n]", " ", text[i:j])); i = j
        elif c == "r" and re.match(r'r#*"', text[i:i + 10]) and (i == 0 or not (text[i - 1].isalnum() or text[i - 1] == "_")):
            m = re.match(r'r(#*)"', text[i:])
            close = '"' + m.group(1)
            j = text.find(close, i + len(m.group(0)))
            j = n if j < 0 else j + len(close)
            out.append(re.sub(r"[^\n]", " ", text[i:j])); i = j
        elif c == '"':
            j = i + 1
            while j < n and text[j] != '"':
                j += 2 if text[j] == "\\" else 1
            out.append(re.sub(r"[^\n]", " ", text[i:j + 1])); i = j + 1
        elif c == "'" and re.match(r"'(\\.|[^\\'])'|'\\u\{[0-9a-fA-F]+\}'|'\\x[0-9a-fA-F]{2}'", text[i:i + 12]):
            m = re.match(r"'(\\.|[^\\'])'|'\\u\{[0-9a-fA-F]+\}'|'\\x[0-9a-fA-F]{2}'", text[i:i + 12])
            out.append(" " * len(m.group(0))); i += len(m.group(0))
        else:
            out.append(c); i += 1
    return "".join(out)


def long_functions(path, code):
    lines = code.split("\n")
    found = []
    for k, line in enumerate(lines):
        m = re.match(r"\s*(pub(\([^)]*\))?\s+)?(const\s+)?(async\s+)?(unsafe\s+)?fn\s+(\w+)", line)
        if not m:
            continue
        depth, started, end = 0, False, None
        for j in range(k, len(lines)):
            for ch in lines[j]:
                if ch == "{":
                    depth += 1; started = True
                elif ch == "}":
                    depth -= 1
                elif ch == ";" and not started and depth == 0:
                    end = j; break
            if end is not None or (started and depth == 0):
                end = j if end is None else end
                break
        if end is not None and started and end - k + 1 > MAX_FN:
            found.append((m.group(6), k + 1, end - k + 1))
    return found


def module_of(crate_src, path):
    rel = os.path.relpath(path, crate_src)[:-3].split(os.sep)
    if rel[-1] in ("lib", "main", "mod"):
        rel = rel[:-1]
    return "::".join(rel)


def cycles(graph):
    """Strongly connected components of more than one node (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]; counter[0] += 1
        stack.append(v); on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w); low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop(); on.discard(w); comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in list(graph):
        if v not in index:
            visit(v)
    return out


def crate_dirs():
    yield "bodyshape", os.path.join(ROOT, "src")
    for name in sorted(os.listdir(os.path.join(ROOT, "crates"))):
        src = os.path.join(ROOT, "crates", name, "src")
        if os.path.isdir(src):
            yield name, src


def main():
    problems = []
    for path in sorted(rust_files()):
        text = open(path, encoding="utf-8").read()
        n = text.count("\n")
        rel = os.path.relpath(path, ROOT)
        if n > MAX_FILE:
            problems.append(f"{rel}: {n} lines (limit {MAX_FILE})")
        for name, line, length in long_functions(path, code_only(text)):
            problems.append(f"{rel}:{line}: fn {name} is {length} lines (limit {MAX_FN})")
    for crate, src in crate_dirs():
        graph = {}
        files = [os.path.join(d, f) for d, _, fs in os.walk(src) for f in fs if f.endswith(".rs")]
        mods = {module_of(src, p): p for p in files}
        for mod, p in mods.items():
            code = code_only(open(p, encoding="utf-8").read())
            # Test modules read their parent; they are not part of the import graph.
            code = code.split("#[cfg(test)]")[0]
            deps = set()
            here = mod.split("::") if mod else []
            paths = [m.group(1).split("::") for m in re.finditer(r"\bcrate::((?:\w+::)*\w+)", code)]
            # `super::x` from a::b is a::x; `child::x` (a `use` of a submodule) is a::b::child::x.
            paths += [here[:-1] + m.group(1).split("::") for m in re.finditer(r"\bsuper::((?:\w+::)*\w+)", code)]
            paths += [here + [m.group(1)] for m in re.finditer(r"\buse\s+(?:\{\s*)?(\w+)::", code)
                      if "::".join(here + [m.group(1)]) in mods]
            for parts in paths:
                for k in range(len(parts), 0, -1):
                    cand = "::".join(parts[:k])
                    if cand in mods and cand != mod:
                        deps.add(cand); break
            if mod.endswith("tests"):
                continue
            graph[mod] = deps
        for comp in cycles(graph):
            problems.append(f"{crate}: import cycle between modules {', '.join(comp)}")
    cgraph = {}
    for crate, src in crate_dirs():
        toml = open(os.path.join(os.path.dirname(src), "Cargo.toml"), encoding="utf-8").read()
        deps_section = toml.split("[dependencies]", 1)[-1].split("\n[", 1)[0]
        cgraph[crate] = {m.group(1) for m in re.finditer(r"^bodyshape-(\w+)", deps_section, re.M)}
    for comp in cycles(cgraph):
        problems.append(f"import cycle between crates {', '.join(comp)}")
    for p in problems:
        print(p)
    print(f"code shape: {len(problems)} over the limits (files ≤ {MAX_FILE} lines, functions ≤ {MAX_FN}, no import cycles)")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
