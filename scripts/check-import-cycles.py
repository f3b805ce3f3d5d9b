"""Import cycles between the files of each crate: a file that names another (`use crate::…`,
`super::…`, `self::…`, or a child module by its name) depends on it; a cycle is a strongly connected
component of that graph with more than one file. Prints each cycle; exits 1 when there is one.
Items are resolved to the deepest module file the path names (a re-export counts as the re-exporting
file). Run by scripts/test.sh: python3 scripts/check-import-cycles.py ."""
import os, re, sys
root = sys.argv[1]
def crate_files(src):
    out = {}
    for d, _, fs in os.walk(src):
        for f in fs:
            if not f.endswith('.rs'): continue
            p = os.path.join(d, f); rel = os.path.relpath(p, src)[:-3].split(os.sep)
            if rel[-1] == 'mod': rel = rel[:-1]
            if rel in (['lib'], ['main']): rel = []
            if rel and rel[0] == 'bin': continue
            out[tuple(rel)] = p
    return out
def strip(s):
    s = re.sub(r'//[^\n]*', '', s)
    return re.sub(r'#\[cfg\(test\)\]\s*mod tests\s*\{.*', '', s, flags=re.S)
def stmt_ok(t):
    return True
def resolve(mods, path):
    # longest prefix that is a module file
    for k in range(len(path), -1, -1):
        if tuple(path[:k]) in mods: return tuple(path[:k])
    return None
total = 0
for crate in sorted(os.listdir(root)):
    for src in [os.path.join(root, crate, 'src'), os.path.join(root, crate, 'mock', 'src')]:
        if not os.path.isdir(src): continue
        mods = crate_files(src); edges = {m: set() for m in mods}
        for m, p in mods.items():
            text = strip(open(p).read())
            is_dir = p.endswith('mod.rs') or p.endswith('lib.rs')
            here = list(m)
            # Paths relative to this module: `child::…` (a `use` or an expression naming a child module).
            for name in set(re.findall(r'(?<![\w:])(\w+)::', text)):
                if name not in ('crate', 'super', 'self') and tuple(here + [name]) in mods:
                    edges[m].add(tuple(here + [name]))
            for stmt in re.findall(r'\b(?:crate|super|self)(?:::\w+)+(?:::\{[^;]*?\})?', text):
                parts = stmt.split('::')
                head = parts[0]
                rest = [x for x in parts[1:] if re.match(r'^\w+$', x)]
                if head == 'crate': base = []
                elif head == 'self': base = here
                else:
                    base = here[:-1]
                    # super::super::
                    while rest and rest[0] == 'super': rest = rest[1:]; base = base[:-1]
                if '{' in stmt:
                    inner = stmt[stmt.index('{')+1:-1]
                    pre = [x for x in stmt[:stmt.index('{')].split('::')[1:] if re.match(r'^\w+$', x)]
                    targets = [base + pre + [t.strip().split('::')[0]] for t in inner.split(',') if t.strip()]
                else:
                    targets = [base + rest]
                for t in targets:
                    if not stmt_ok(t): continue
                    r = resolve(mods, t)
                    if r is not None and r != m and not (len(r) < len(m) and m[:len(r)] == r and False):
                        edges[m].add(r)
        # cycles: strongly connected components (Tarjan)
        index = {}; low = {}; st = []; on = set(); sccs = []; c = [0]
        sys.setrecursionlimit(10000)
        def sc(v):
            index[v] = low[v] = c[0]; c[0] += 1; st.append(v); on.add(v)
            for w in edges[v]:
                if w not in index: sc(w); low[v] = min(low[v], low[w])
                elif w in on: low[v] = min(low[v], index[w])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = st.pop(); on.discard(w); comp.append(w)
                    if w == v: break
                if len(comp) > 1: sccs.append(comp)
        for v in mods:
            if v not in index: sc(v)
        for comp in sccs:
            total += 1
            print(f'{src}: cycle among', sorted('::'.join(x) or 'lib' for x in comp))
print(f'import cycles between files: {total}')
sys.exit(1 if total else 0)
