"""
docs/architecture.md says which package imports which; the code must agree (read with ast).

Also: the repository's docs and code stand on their own (no pointer to a folder outside the
repository), and the product code and docs carry no change history in the form of issue
numbers (git log holds that).
"""
import ast
from pathlib import Path
import re
import subprocess

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = sorted(p.parent.name for p in ROOT.glob('*/package.xml'))
DOC = ROOT / 'docs' / 'architecture.md'
_LINE = re.compile(r'^- `(\w+)` imports (.*)$')


def _code_graph() -> dict[str, set[str]]:
    graph = {}
    for pkg in PACKAGES:
        deps: set[str] = set()
        files = list((ROOT / pkg / pkg).rglob('*.py')) + list((ROOT / pkg).glob('launch/*.py'))
        for path in files:
            for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
                if isinstance(node, ast.Import):
                    deps.update(a.name.split('.')[0] for a in node.names)
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    deps.add(node.module.split('.')[0])
        graph[pkg] = (deps & set(PACKAGES)) - {pkg}
    return graph


def _doc_graph() -> dict[str, set[str]]:
    graph = {}
    for line in DOC.read_text(encoding='utf-8').splitlines():
        m = _LINE.match(line.strip())
        if m:
            names = set(re.findall(r'`(\w+)`', m.group(2)))
            graph[m.group(1)] = names
    return graph


def test_the_documented_import_graph_is_the_code_s() -> None:
    assert _doc_graph() == _code_graph()


def test_the_import_graph_has_no_cycle() -> None:
    graph = _code_graph()
    state: dict[str, int] = {}

    def visit(pkg: str, path: tuple[str, ...]) -> None:
        assert state.get(pkg) != 1, f'import cycle: {" -> ".join(path + (pkg,))}'
        if state.get(pkg) == 2:
            return
        state[pkg] = 1
        for dep in sorted(graph[pkg]):
            visit(dep, path + (pkg,))
        state[pkg] = 2

    for pkg in PACKAGES:
        visit(pkg, ())


def _tracked(*patterns: str) -> list[Path]:
    out = subprocess.run(['git', 'ls-files', *patterns], cwd=ROOT, capture_output=True,
                         text=True, check=True).stdout.split()
    return [ROOT / p for p in out]


def test_nothing_points_outside_the_repository() -> None:
    hits = [str(p.relative_to(ROOT)) for p in _tracked('*.md', '*.py', '*.yaml', '*.xml')
            if '../shared' in p.read_text(encoding='utf-8', errors='replace')
            and p.name != 'test_architecture_doc.py']
    assert not hits, f'files that point to ../shared, which users do not have: {hits}'


def test_no_issue_numbers_in_product_code_or_docs() -> None:
    pattern = re.compile(r'\b(issue|task)s? #?\d+', re.IGNORECASE)
    files = [p for p in _tracked('*.md', '*.py', '*.yaml', '*.xml', 'launch_scripts/*')
             if '/test/' not in f'/{p.relative_to(ROOT)}' and p.is_file()]
    hits = [f'{p.relative_to(ROOT)}: {m.group(0)}' for p in files
            for m in pattern.finditer(p.read_text(encoding='utf-8', errors='replace'))]
    assert not hits, f'issue numbers (history belongs in git log): {hits}'
