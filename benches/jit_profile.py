"""The report of benches/jit_profile.sh: samples per JIT mapping, per function of one mapping
(a run of instructions ending in `ret`) and its hottest instructions; the mapping's
disassembly annotated with sample counts in OUT/annotated.txt."""
import collections
import re
import subprocess
import sys

out, rank = sys.argv[1], int(sys.argv[2])
ips = collections.Counter()
for line in open(f"{out}/ips.txt"):
    count, addr = line.split()
    ips[int(addr, 16)] += int(count)
total = sum(ips.values())
maps = []
for line in open(f"{out}/maps.txt"):
    lo, hi = (int(x, 16) for x in line.split()[0].split("-"))
    maps.append((sum(c for a, c in ips.items() if lo <= a < hi), lo, hi))
maps.sort(reverse=True)
print(f"{total} samples, {sum(m[0] for m in maps)} in JIT code; mappings by samples:")
for i, (s, lo, hi) in enumerate(maps[:8]):
    print(f"  #{i} {s:6d} {100 * s / max(total, 1):5.1f}%  {lo:x}-{hi:x} ({(hi - lo) // 1024} KiB)")
if rank >= len(maps):
    sys.exit(0)
s, lo, _ = maps[rank]
dis = subprocess.run(["objdump", "-D", "-b", "binary", "-mi386:x86-64", f"--adjust-vma={lo:#x}", f"{out}/{lo:#x}.bin"],
                     capture_output=True, text=True, check=True).stdout
rows = []
for line in dis.splitlines():
    m = re.match(r"\s*([0-9a-f]+):", line)
    if m:
        rows.append((ips.get(int(m.group(1), 16), 0), line))
with open(f"{out}/annotated.txt", "w") as f:
    for c, line in rows:
        f.write(f"{c:6d} {line}\n" if c else f"       {line}\n")
funcs, start, acc, n = [], None, 0, 0
for c, line in rows:
    if start is None:
        start, acc, n = line.split(":")[0].strip(), 0, 0
    acc, n = acc + c, n + 1
    if line.rstrip().endswith("ret"):
        funcs.append((acc, start, n))
        start = None
if start is not None:
    funcs.append((acc, start, n))
print(f"mapping #{rank}: functions by samples (of {s}):")
for acc, start, n in sorted(funcs, reverse=True)[:6]:
    print(f"  {acc:6d} {100 * acc / max(s, 1):5.1f}%  at {start}, {n} instructions")
print("hottest instructions (the one after a stalled load takes its samples):")
for c, line in sorted(rows, key=lambda r: -r[0])[:12]:
    print(f"  {c:6d} {line.strip()[:100]}")
