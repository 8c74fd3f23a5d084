"""Reads a CLI11 --help text on stdin; prints the valued options that show no default (one per line)."""
import re
import sys

lines = sys.stdin.read().splitlines()
missing = []
for i, line in enumerate(lines):
    m = re.match(r'^\s+(?:-\w,)?(--[\w-]+)(.*)$', line)
    if not m or m.group(1) == '--help':
        continue
    rest = m.group(2)
    parts = re.split(r'\s{2,}', rest.strip(), maxsplit=1)
    spec = parts[0] if rest.startswith(' ') and not rest.startswith('  ') else ''
    desc = parts[1] if len(parts) > 1 and spec else (rest.strip() if not spec else '')
    # The description may wrap onto the next indented lines.
    j = i + 1
    while j < len(lines) and re.match(r'^\s{20,}\S', lines[j]) and not re.match(r'^\s+-', lines[j]):
        desc += ' ' + lines[j].strip()
        j += 1
    if not spec or spec in ('FLAG',):
        continue  # a flag takes no value
    if '=' in spec or 'REQUIRED' in spec or 'default' in desc.lower():
        continue
    missing.append(m.group(1))
print(' '.join(missing))
