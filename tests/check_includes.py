#!/usr/bin/env python3
"""check_includes.py: the layering of the source tree as a check.

Every folder of production code has a rule: the folders whose headers its
files may include (its own always). A quoted include is resolved by the
header's name, which is unique in the tree (the check fails on a name
that is not, since then the build's include path, not the folder, decides
what a file gets). A folder with sources and no rule fails too, so a new
folder must say where it stands. Some folders also have system headers
they must not include: the analysis library opens no socket and no
database, the scene loaders never touch Embree.

The layers, bottom up (ARCHITECTURE.md draws them):
  proto          the wire, moments, errors, files: depends on nothing above
  image          EXR/HDR/PNG files
  worker/scene   the scene description and its loaders
  worker/render  the path tracer
  worker         the converge-worker process
  daemon/analysis  denoisers, estimator, goal, pass loop, outputs
  daemon         the coordinator
  cli            the converge command
tests/ and bench/ may include anything: they exercise every layer.

usage: check_includes.py [SOURCE_ROOT]   (exit 0 clean, 1 with each violation listed)
       check_includes.py --self-test     (the check finds planted violations)
"""
import os
import re
import sys
import tempfile

RULES = {
    "proto": set(),
    "image": {"proto"},
    "worker/scene": {"proto", "image"},
    "worker/render": {"worker/scene", "proto", "image"},
    "worker": {"worker/render", "worker/scene", "proto", "image"},
    "daemon/analysis": {"proto", "image"},
    # The coordinator checks uploaded scenes with the renderer.
    "daemon": {"daemon/analysis", "worker/render", "worker/scene", "proto", "image"},
    "cli": {"daemon/analysis", "worker/render", "worker/scene", "proto", "image"},
}
FORBIDDEN_SYSTEM = {
    "daemon/analysis": re.compile(
        r"^(sqlite3\.h|microhttpd\.h|sys/socket\.h|netinet/.*|arpa/.*|netdb\.h|sys/un\.h|poll\.h"
        r"|sys/epoll\.h|embree3/.*)$"),
    "worker/scene": re.compile(r"^(embree3/.*|sys/socket\.h|netinet/.*|sqlite3\.h|microhttpd\.h)$"),
    "worker/render": re.compile(r"^(sys/socket\.h|netinet/.*|arpa/.*|sqlite3\.h|microhttpd\.h)$"),
    "proto": re.compile(r"^(sqlite3\.h|microhttpd\.h|embree3/.*)$"),
}
FREE = ("tests", "bench")  # may include anything
SKIP_DIRS = {".git", "node_modules", "scenes", "web", "deploy", "scripts"}
INCLUDE = re.compile(r'^\s*#\s*include\s*([<"])([^">]+)[">]')


def source_files(root):
    for dirpath, dirnames, filenames in os.walk(root):
        rel_dir = os.path.relpath(dirpath, root).replace(os.sep, "/")
        if rel_dir == ".":
            rel_dir = ""
        top = rel_dir.split("/")[0] if rel_dir else ""
        # Build folders hold generated sources; they are no layer.
        dirnames[:] = [d for d in dirnames if d not in SKIP_DIRS
                       and not (rel_dir == "" and d.startswith((".", "build")))]
        if top in SKIP_DIRS:
            continue
        for name in filenames:
            if name.endswith((".c", ".h")):
                yield (rel_dir, name)


def check(root):
    files = list(source_files(root))
    where = {}
    problems = []
    for folder, name in files:
        if name.endswith(".h"):
            where.setdefault(name, []).append(folder)
    for name, folders in sorted(where.items()):
        if len(folders) > 1:
            problems.append(f"header name {name} is in {', '.join(sorted(folders))}: "
                            "names must be unique in the tree")
    for folder, name in files:
        if folder.split("/")[0] in FREE:
            continue
        if folder not in RULES:
            problems.append(f"{folder or '.'}/{name}: folder {folder or '.'} has no include rule "
                            "(add it to tests/check_includes.py and ARCHITECTURE.md)")
            continue
        allowed = RULES[folder] | {folder}
        path = os.path.join(root, folder, name)
        with open(path, encoding="utf-8", errors="replace") as f:
            for number, line in enumerate(f, 1):
                m = INCLUDE.match(line)
                if not m:
                    continue
                kind, target = m.groups()
                here = f"{folder}/{name}:{number}"
                if kind == "<":
                    bad = FORBIDDEN_SYSTEM.get(folder)
                    if bad and bad.match(target):
                        problems.append(f"{here}: <{target}> is not for {folder}/")
                    continue
                base = os.path.basename(target)
                homes = where.get(base)
                if not homes:
                    if not base.endswith(".h"):
                        problems.append(f'{here}: includes "{target}", not a header of the tree')
                    # A quoted header not in the tree is a library's: not a layer.
                    continue
                home = homes[0]
                if home not in allowed:
                    problems.append(f'{here}: includes "{target}" from {home}/, '
                                    f"which {folder}/ may not use (it may use: "
                                    f"{', '.join(sorted(allowed))})")
    return problems, len(files)


def write(root, rel, text):
    path = os.path.join(root, rel)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as f:
        f.write(text)


def self_test():
    """Plants each kind of violation in a small tree and expects each found."""
    with tempfile.TemporaryDirectory() as root:
        write(root, "proto/cv_error.h", "")
        write(root, "daemon/cv_farm.h", '#include "cv_error.h"\n')
        write(root, "daemon/analysis/cv_denoise.h", '#include "cv_error.h"\n')
        write(root, "worker/cv_worker.h", "")
        write(root, "worker/render/cv_render.h", '#include "cv_error.h"\n')
        write(root, "tests/test_any.c", '#include "cv_farm.h"\n#include "cv_worker.h"\n')
        clean, _ = check(root)
        assert clean == [], clean
        write(root, "daemon/analysis/estimate.c", '#include "cv_denoise.h"\n#include "cv_farm.h"\n')
        write(root, "daemon/analysis/report.c", "#include <sqlite3.h>\n")
        write(root, "worker/render/render.c", '#include "cv_render.h"\n#include "cv_worker.h"\n')
        write(root, "proto/wire.c", '#include "cv_error.h"\n#include "cv_denoise.h"\n')
        write(root, "newdir/x.c", "")
        write(root, "image/cv_error.h", "")
        found, _ = check(root)
        expect = ["daemon/analysis/estimate.c:2", "daemon/analysis/report.c:1",
                  "worker/render/render.c:2", "proto/wire.c:2", "newdir/x.c", "header name cv_error.h"]
        for e in expect:
            if not any(e in p for p in found):
                print(f"self-test: the check missed {e}; it found: {found}")
                return 1
        if len(found) != len(expect):
            print(f"self-test: expected {len(expect)} problems, found {len(found)}: {found}")
            return 1
    print(f"self-test: all {len(expect)} planted violations found, a clean tree passes")
    return 0


def main():
    if len(sys.argv) > 1 and sys.argv[1] == "--self-test":
        return self_test()
    root = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..")
    problems, count = check(root)
    for p in problems:
        print(p)
    print(f"{count} source files, {len(problems)} include-rule violation(s)")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
