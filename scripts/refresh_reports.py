#!/usr/bin/env python3
"""Replace every marked table (`<!-- report DIR -->` … `<!-- /report -->`) in README.md and
docs/*.md with what `spt-vcc report DIR` prints now, the check `tests/docs.rs` makes.

    python3 scripts/refresh_reports.py [SPT_VCC]   (default: target/release/spt-vcc)
"""
import glob
import re
import subprocess
import sys

EXE = sys.argv[1] if len(sys.argv) > 1 else "target/release/spt-vcc"
MARK = re.compile(r"(<!-- report ([^>]*?) -->\n)(.*?)(\n<!-- /report -->)", re.S)


def refresh(text):
    def table(m):
        out = subprocess.run([EXE, "report", *m.group(2).split()], capture_output=True, text=True)
        if out.returncode != 0:
            sys.exit(f"spt-vcc report {m.group(2)} failed: {out.stderr}")
        return m.group(1) + out.stdout.strip() + m.group(4)

    return MARK.sub(table, text)


for page in ["README.md", *sorted(glob.glob("docs/*.md"))]:
    with open(page) as f:
        old = f.read()
    new = refresh(old)
    if new != old:
        with open(page, "w") as f:
            f.write(new)
        print(f"{page}: tables refreshed")
