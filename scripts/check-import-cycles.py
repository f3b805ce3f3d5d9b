"""Import cycles between the files of each crate: a file that names another (`use crate::…`,
`super::…`, `self::…`, or a child module by its name) depends on it; a cycle is a strongly connected
component of that graph with more than one file. Prints each cycle; exits 1 when there is one.
Items are resolved to the deepest module file the path names (a re-export counts as the re-exporting
file). Run by scripts/test.sh: python3 scripts/check-import-cycles.py ."""
import os, re, sys, tempfile

def self_test():
    """A tree with two known cycles (siblings; a parent and a child through `use super::{…}` and a
    re-export) and one file that only points down; the check must report exactly the two."""
    files = {
        'x/Cargo.toml': '[package]\nname = "x"\n',
        'x/src/lib.rs': 'pub mod a;\npub mod b;\npub mod p;\npub mod leaf;\n',
        'x/src/a.rs': 'use crate::b::B;\npub struct A;\n',
        'x/src/b.rs': 'pub struct B;\nfn f() -> super::a::A { super::a::A }\n',
        'x/src/p/mod.rs': 'mod c;\npub use c::C;\npub struct P;\n',
        'x/src/p/c.rs': 'use super::{P};\npub struct C(P);\n',
        'x/src/leaf.rs': 'use crate::a::A;\npub(crate) fn g(_: &A) {}\n',
    }
    with tempfile.TemporaryDirectory() as d:
        for rel, text in files.items():
            os.makedirs(os.path.dirname(os.path.join(d, rel)), exist_ok=True)
            open(os.path.join(d, rel), 'w').write(text)
        found = check(d, quiet=True)
    want = [['a', 'b'], ['p', 'p::c']]
    if sorted(found) != want:
        print(f'self-test failed: found {sorted(found)}, expected {want}')
        sys.exit(2)
    print('import-cycle check: self-test passed')

def check(root, quiet=False):
    found = []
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
    def resolve(mods, path):
        # longest prefix that is a module file
        for k in range(len(path), -1, -1):
            if tuple(path[:k]) in mods: return tuple(path[:k])
        return None
    sources = []
    for d, dirs, fs in os.walk(root):
        dirs[:] = sorted(x for x in dirs if x not in ('target', '.git', 'node_modules'))
        if 'Cargo.toml' in fs and os.path.isdir(os.path.join(d, 'src')):
            sources.append(os.path.join(d, 'src'))
    for src in sources:
        mods = crate_files(src); edges = {m: set() for m in mods}
        for m, p in mods.items():
            text = strip(open(p).read())
            here = list(m)
            # Paths relative to this module: `child::…` (a `use` or an expression naming a child module).
            for name in set(re.findall(r'(?<![\w:])(\w+)::', text)):
                if name not in ('crate', 'super', 'self') and tuple(here + [name]) in mods:
                    edges[m].add(tuple(here + [name]))
            for stmt in re.findall(r'\b(?:crate|super|self)(?:(?:::\w+)+(?:::\{[^;]*?\})?|::\{[^;]*?\})', text):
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
                    r = resolve(mods, t)
                    if r is not None and r != m:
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
            names = sorted('::'.join(x) or 'lib' for x in comp)
            found.append(names)
            if not quiet: print(f'{src}: cycle among', names)
    return found

if __name__ == '__main__':
    if sys.argv[1:] == ['--self-test']:
        self_test(); sys.exit(0)
    n = len(check(sys.argv[1]))
    print(f'import cycles between files: {n}')
    sys.exit(1 if n else 0)
