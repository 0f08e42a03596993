#!/usr/bin/env python3
"""Rewrites docs/VALIDATION.md's summary table from fresh runs of the validation tests.

Each validation test prints what it measured, before it asserts, as one line

    runout-validation <TAB> case <TAB> quantity <TAB> measured <TAB> reference <TAB> held

(`tests/common::record`). This script builds the tests, runs the test binaries that
measure against a reference with --nocapture, gathers those lines, and rewrites the
table between the `<!-- validation:begin -->` and `<!-- validation:end -->` markers
of docs/VALIDATION.md, stamped with the date and revision. It prints every number that
changed against the table it replaces, and the rows that are new or gone, so a rerun
says what moved.

    python3 bench/validation.py                  # every validation test (about 15 minutes on 2 cores)
    python3 bench/validation.py --tests bingham,rest
    python3 bench/validation.py --dry-run        # print the table, leave the file alone

A test that fails still prints what it measured; the script then reports the failure
and leaves the document alone, since a table of a failing suite is not today's numbers.
"""
import argparse
import datetime
import os
import re
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
DOC = os.path.join(REPO, "docs", "VALIDATION.md")
BEGIN, END = "<!-- validation:begin -->", "<!-- validation:end -->"
TESTS = ["dam_break", "hydrostatic", "three_d", "poiseuille", "bingham", "rest", "basal", "collapse", "laigle", "dem"]
HEADER = "| case | measured | runout | reference | CI holds it to |"


def run_tests(names):
    """Runs each test binary; returns its records and the names of the binaries that failed."""
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    subprocess.run(["cargo", "build", "--release", "--tests"], cwd=REPO, check=True, env=env)
    records, failed = [], []
    for name in names:
        print(f"validation: running tests/{name}.rs", file=sys.stderr, flush=True)
        out = subprocess.run(["cargo", "test", "--release", "--test", name, "--", "--nocapture"],
                             cwd=REPO, env=env, capture_output=True, text=True)
        got = [line.split("\t")[1:] for line in out.stdout.splitlines() if line.startswith("runout-validation\t")]
        records += [r for r in got if len(r) == 5]
        if out.returncode != 0:
            failed.append(name)
            print(out.stdout[-4000:], out.stderr[-4000:], sep="\n", file=sys.stderr)
    return records, failed


def table(records):
    rows = [HEADER, "|---|---|---|---|---|"]
    rows += ["| " + " | ".join(cell.replace("|", "\\|") for cell in r) + " |" for r in records]
    return rows


def old_values(text):
    """(case, quantity) -> measured, from the table now in the document."""
    if BEGIN not in text:
        return {}
    block = text.split(BEGIN, 1)[1].split(END, 1)[0]
    values = {}
    for line in block.splitlines():
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
        if len(cells) == 5 and cells[0] not in ("case", "---"):
            values[(cells[0], cells[1])] = cells[2]
    return values


def revision():
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=REPO, capture_output=True, text=True).stdout.strip()
        return rev + (" with local changes" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown revision"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tests", default=",".join(TESTS), help="test files to run (names under tests/, comma-separated)")
    ap.add_argument("--dry-run", action="store_true", help="print the table; do not rewrite the document")
    args = ap.parse_args()
    names = [n for n in args.tests.split(",") if n]
    records, failed = run_tests(names)
    text = open(DOC).read()
    old = old_values(text)
    new = {(r[0], r[1]): r[2] for r in records}
    for key in new:
        if key in old and old[key] != new[key]:
            print(f"changed   {key[0]}, {key[1]}: {old[key]} -> {new[key]}")
        elif key not in old:
            print(f"new       {key[0]}, {key[1]}: {new[key]}")
    if set(names) == set(TESTS):
        for key in old:
            if key not in new:
                print(f"gone      {key[0]}, {key[1]}: {old[key]}")
    if failed:
        sys.exit(f"validation: tests failed in {', '.join(failed)}; {DOC} left as it was")
    if set(names) != set(TESTS):
        # A partial run keeps the other rows as they were.
        kept = [[k[0], k[1], v] for k, v in old.items() if k not in new]
        block_rows = {(c[0], c[1]): c for c in (
            [x.strip() for x in re.split(r"(?<!\\)\|", line)[1:-1]]
            for line in text.split(BEGIN, 1)[1].split(END, 1)[0].splitlines() if line.startswith("| "))}
        records = [block_rows[(k[0], k[1])] for k in kept] + records
    stamp = f"Rewritten by `python3 bench/validation.py` on {datetime.date.today()} at {revision()}, from {len(records)} numbers the tests measured."
    body = "\n".join([BEGIN, stamp, "", *table(records), END])
    if args.dry_run:
        print(body)
        return
    if BEGIN in text:
        head, rest = text.split(BEGIN, 1)
        text = head + body + rest.split(END, 1)[1]
    else:
        sys.exit(f"{DOC} has no {BEGIN} marker")
    tmp = DOC + ".partial"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, DOC)
    print(f"validation: {DOC} rewritten ({len(records)} rows)", file=sys.stderr)


if __name__ == "__main__":
    main()
