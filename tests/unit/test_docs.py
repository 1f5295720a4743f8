"""Documentation checks: the MkDocs site builds with --strict, the API page documents every public name,
the CLI reference is generated from the live typer app, the math is handed to MathJax, and every
docstring example (in src/demcg and in the docs pages) runs.

The site build needs the docs extra (mkdocs, mkdocs-material, mkdocstrings[python]); those tests skip
when it is not installed. The doctests need nothing extra.
"""

from __future__ import annotations

import doctest
import importlib
import importlib.util
import os
import pkgutil
import re
import subprocess
import sys
import time
from pathlib import Path
from types import ModuleType

import pytest

import demcg

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
DOCTEST_FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
# modules that must not be imported by the doctest collection (running them has side effects)
NO_DOCTEST = {"demcg.__main__"}
# modules that reference/api.md must document as soon as they exist (they were written in parallel)
PENDING_API_MODULES = (
    "demcg.kernels", "demcg.meshes.uniform", "demcg.meshes.vtk", "demcg.meshes.openfoam", "demcg.fields",
    "demcg.api", "demcg.analysis.fits", "demcg.series", "demcg.validation",
)
# modules that are not part of the documented API (command-line front ends and engine/reader internals);
# every other module of the package must have an entry on the API page
INTERNAL_MODULES = re.compile(
    r"^demcg\.(__main__|_version|cli(\..*)?|engine|engine\.(?!sums$).*|analysis"
    r"|readers\.openfoam\.(binary|case|check|cloud|forces|lists|mesh|nesting|reconcile|walks)|readers\.(text|script)"
    r"|readers\.lammps\.(balance|build|columns|dump|local|series))$"
)


def _have_docs_tools() -> str | None:
    for mod in ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python"):
        if importlib.util.find_spec(mod.split(".")[0]) is None:
            return mod
        try:
            importlib.import_module(mod)
        except ImportError:
            return mod
    return None


def _load_hooks() -> ModuleType:
    spec = importlib.util.spec_from_file_location("demcg_docs_hooks", DOCS / "hooks.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# --------------------------------------------------------------------------- the built site
@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    missing = _have_docs_tools()
    if missing is not None:
        pytest.skip(f"{missing} is not installed (pip install '.[docs]') - cannot build the documentation")
    out = tmp_path_factory.mktemp("site")
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml"), "-d", str(out)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=600,
    )
    elapsed = time.perf_counter() - t0
    assert proc.returncode == 0, f"mkdocs build --strict failed ({elapsed:.1f} s):\n{proc.stderr[-5000:]}"
    return out


def _html_ids(page: Path) -> set[str]:
    return set(re.findall(r'\sid="([^"]+)"', page.read_text(encoding="utf-8")))


def test_api_page_documents_every_public_name(site: Path) -> None:
    ids = _html_ids(site / "reference" / "api" / "index.html")
    missing = [name for name in demcg.__all__ if f"demcg.{name}" not in ids]
    assert not missing, f"names of demcg.__all__ without an entry in reference/api.md: {missing}"


def test_api_source_enables_every_existing_module() -> None:
    """A module listed in api.md's commented block must be enabled once it exists (else it is undocumented)."""
    text = (DOCS / "reference" / "api.md").read_text(encoding="utf-8")
    active = re.sub(r"<!--.*?-->", "", text, flags=re.S)
    referenced = set(re.findall(r"^:::\s+(\S+)", active, flags=re.M))
    for mod in ("demcg", "demcg.snapshot", "demcg.errors", "demcg.readers", "demcg.meshes", "demcg.engine.sums"):
        assert mod in referenced, f"reference/api.md does not document {mod}"
    landed = [m for m in PENDING_API_MODULES if importlib.util.find_spec(m) is not None]
    not_enabled = [m for m in landed if m not in referenced]
    assert not not_enabled, f"modules exist but are still commented out in docs/reference/api.md: {not_enabled}"


def test_api_page_documents_every_public_module(site: Path) -> None:
    """Every importable module of the package (but the internal ones) has its own entry on the API page."""
    ids = _html_ids(site / "reference" / "api" / "index.html")
    public = [m for m in _package_modules() if m != "demcg" and not INTERNAL_MODULES.match(m)]
    for mod in ("demcg.demo", "demcg.analysis.binning", "demcg.analysis.rheology", "demcg.analysis.widthscan",
                "demcg.writers.openfoam"):
        assert mod in public
    missing = [m for m in public if m not in ids]
    assert not missing, f"public modules without an entry in docs/reference/api.md: {missing}"


def test_cli_reference_lists_every_command(site: Path) -> None:
    import typer

    from demcg.cli import app

    hooks = _load_hooks()
    paths = [path for path, _ in hooks._walk(typer.main.get_command(app), "demcg", None)]
    html = (site / "reference" / "cli" / "index.html").read_text(encoding="utf-8")
    assert hooks.MARKER not in html
    for path in paths:
        assert f"$ {path} --help" in html, f"`{path} --help` missing from the CLI reference"
    assert "Usage: demcg [OPTIONS] COMMAND [ARGS]..." in html


def test_math_is_handed_to_mathjax(site: Path) -> None:
    html = (site / "theory" / "index.html").read_text(encoding="utf-8")
    assert "javascripts/mathjax.js" in html and "tex-mml-chtml.js" in html
    blocks = re.findall(r'<(span|div) class="arithmatex">(.*?)</\1>', html, flags=re.S)
    displays = [b for tag, b in blocks if tag == "div"]
    assert len(displays) >= 10 and len(blocks) >= 100, (len(displays), len(blocks))
    for _, tex in blocks:
        assert tex.count("{") == tex.count("}"), f"unbalanced braces in {tex[:80]!r}"
        assert tex.startswith(("\\(", "\\[")), f"math not in MathJax delimiters: {tex[:80]!r}"
    # no formula left unconverted: a '$' outside math, code and scripts means arithmatex missed it
    rest = re.sub(r'<(span|div) class="arithmatex">.*?</\1>', "", html, flags=re.S)
    rest = re.sub(r"<(code|script|pre)\b.*?</\1>", "", rest, flags=re.S)
    assert "$" not in rest


MATHJAX_CHECK_JS = r"""
const {mathjax} = require('mathjax-full/js/mathjax.js');
const {TeX} = require('mathjax-full/js/input/tex.js');
const {SVG} = require('mathjax-full/js/output/svg.js');
const {liteAdaptor} = require('mathjax-full/js/adaptors/liteAdaptor.js');
const {RegisterHTMLHandler} = require('mathjax-full/js/handlers/html.js');
const {AllPackages} = require('mathjax-full/js/input/tex/AllPackages.js');
const adaptor = liteAdaptor(); RegisterHTMLHandler(adaptor);
// without 'noundefined' an unknown macro is an error instead of red text
const tex = new TeX({packages: AllPackages.filter((p) => p !== 'noundefined')});
const doc = mathjax.document('', {InputJax: tex, OutputJax: new SVG({fontCache: 'none'})});
const items = JSON.parse(require('fs').readFileSync(process.argv[2], 'utf8'));
const bad = [];
for (const it of items) {
  let msg = null;
  try {
    const out = adaptor.outerHTML(doc.convert(it.tex, {display: it.display}));
    const m = out.match(/data-mjx-error="([^"]*)"/);
    if (m || out.includes('<merror')) msg = m ? m[1] : 'merror';
  } catch (e) { msg = e.message; }
  if (msg) bad.push(`${it.page}: ${msg}: ${it.tex.slice(0, 100)}`);
}
console.log(JSON.stringify({n: items.length, bad}));
"""


def _mathjax_node() -> str | None:
    """``node`` if it can load mathjax-full (e.g. ``npm install mathjax-full@3`` and NODE_PATH), else None."""
    import shutil

    node = shutil.which("node")
    if node is None:
        return None
    local = ROOT / ".ci-node" / "node_modules"  # where ci/install_system.sh puts it
    if local.is_dir() and str(local) not in os.environ.get("NODE_PATH", "").split(os.pathsep):
        os.environ["NODE_PATH"] = os.pathsep.join(p for p in (os.environ.get("NODE_PATH"), str(local)) if p)
    probe = subprocess.run([node, "-e", "require.resolve('mathjax-full/js/mathjax.js')"],
                           capture_output=True, text=True, timeout=60, env=os.environ.copy())
    return node if probe.returncode == 0 else None


def test_math_typesets_with_mathjax(site: Path, tmp_path: Path) -> None:
    """Every formula of the site is valid TeX for MathJax 3 (no parse error, no undefined macro)."""
    import html as html_mod
    import json

    node = _mathjax_node()
    if node is None:
        pytest.skip("node with mathjax-full not available (bash ci/install_system.sh, or npm install mathjax-full@3 "
                    "and set NODE_PATH)")
    items = []
    for page in sorted(site.rglob("index.html")):
        text = page.read_text(encoding="utf-8")
        for tag, tex in re.findall(r'<(span|div) class="arithmatex">(.*?)</\1>', text, flags=re.S):
            t = html_mod.unescape(tex).strip()
            items.append({"page": str(page.relative_to(site)), "tex": t[2:-2], "display": tag == "div"})
    assert len(items) > 100
    (tmp_path / "items.json").write_text(json.dumps(items), encoding="utf-8")
    (tmp_path / "check.js").write_text(MATHJAX_CHECK_JS, encoding="utf-8")
    proc = subprocess.run([node, str(tmp_path / "check.js"), str(tmp_path / "items.json")],
                          capture_output=True, text=True, timeout=300, env=os.environ.copy())
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["n"] == len(items)
    assert not result["bad"], "formulas MathJax cannot typeset:\n" + "\n".join(result["bad"])


def test_cli_hook_renders_nested_commands() -> None:
    """The hook walks groups: every sub-command gets a section with its own usage and options."""
    import typer

    app = typer.Typer(name="prog", help="Top help.", add_completion=False)
    fit = typer.Typer(help="Fit laws.")
    app.add_typer(fit, name="fit")

    @app.command()
    def info(path: str, verbose: bool = typer.Option(False, "--verbose", help="Say more.")) -> None:
        """Describe PATH."""

    @fit.command()
    def bagnold(csv: str, h: float = typer.Option(0.1, help="Surface height [m].")) -> None:
        """Fit the Bagnold profile."""

    @fit.command(hidden=True)
    def secret() -> None:
        """Not documented."""

    md = _load_hooks().render_cli_reference(app, name="prog")
    heads = re.findall(r"^(#+) `([^`]+)`$", md, flags=re.M)
    assert heads == [("##", "prog"), ("###", "prog info"), ("###", "prog fit"), ("####", "prog fit bagnold")]
    assert "Usage: prog fit bagnold [OPTIONS]" in md
    assert "Surface height [m]." in md and "Say more." in md
    assert "secret" not in md
    assert "\x1b[" not in md  # plain text, no terminal escapes


# --------------------------------------------------------------------------- docstring examples
def _package_modules() -> list[str]:
    names = ["demcg"]
    for info in pkgutil.walk_packages(demcg.__path__, "demcg."):
        if info.name not in NO_DOCTEST:
            names.append(info.name)
    return sorted(names)


@pytest.mark.parametrize("modname", _package_modules())
def test_docstring_examples(modname: str) -> None:
    mod = importlib.import_module(modname)
    result = doctest.testmod(mod, optionflags=DOCTEST_FLAGS, report=True, verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} docstring examples failed in {modname}"


def test_docstring_examples_exist() -> None:
    """The doctest collection finds the package's examples (so the per-module test cannot pass vacuously)."""
    finder = doctest.DocTestFinder()
    from demcg import snapshot

    examples = sum(len(t.examples) for t in finder.find(snapshot))
    assert examples >= 2


DOC_PAGES_WITH_EXAMPLES = sorted(p for p in DOCS.rglob("*.md") if ">>> " in p.read_text(encoding="utf-8"))


@pytest.mark.parametrize("page", DOC_PAGES_WITH_EXAMPLES, ids=lambda p: str(p.relative_to(DOCS)))
def test_doc_page_examples(page: Path) -> None:
    result = doctest.testfile(str(page), module_relative=False, optionflags=DOCTEST_FLAGS, report=True)
    assert result.attempted > 0 and result.failed == 0, f"{page}: {result.failed} of {result.attempted} failed"


# --------------------------------------------------------------------------- docstring syntax
#: known docstring problems ("module.object"), to be fixed in the modules; remove an entry once fixed
KNOWN_DOCSTRING_PROBLEMS = {
    # the "Access a field as ..." paragraph sits inside the Parameters section (move it above it)
    "demcg.fields.Fields",
}


def test_docstrings_parse_cleanly() -> None:
    """Every docstring of the modules on the API page parses as numpy style without griffe warnings.

    The site build turns these warnings off (mkdocs.yml, docstring_options) so that it stays usable;
    this test keeps them visible.
    """
    griffe = pytest.importorskip("griffe", reason="griffe (from mkdocstrings[python]) is not installed")
    import logging

    text = re.sub(r"<!--.*?-->", "", (DOCS / "reference" / "api.md").read_text(encoding="utf-8"), flags=re.S)
    modules = re.findall(r"^:::\s+(\S+)", text, flags=re.M)
    loader = griffe.GriffeLoader(search_paths=[str(ROOT / "src")], docstring_parser=griffe.Parser.numpy)
    package = loader.load("demcg")

    records: list[str] = []

    class _Collect(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            if record.levelno >= logging.WARNING:
                records.append(record.getMessage())

    def walk(obj: object) -> list[object]:
        out = [obj]
        for member in getattr(obj, "members", {}).values():
            if not getattr(member, "is_alias", False):
                out.extend(walk(member))
        return out

    handler = _Collect()
    logger = logging.getLogger("griffe")
    logger.addHandler(handler)
    problems: dict[str, list[str]] = {}
    try:
        for modname in modules:
            obj = package if modname == "demcg" else package[modname.removeprefix("demcg.")]
            for item in walk(obj):
                doc = getattr(item, "docstring", None)
                if doc is None:
                    continue
                records.clear()
                griffe.parse(doc, griffe.Parser.numpy)
                if records:
                    problems[item.path] = list(records)  # type: ignore[attr-defined]
    finally:
        logger.removeHandler(handler)
    new = {k: v for k, v in problems.items() if k not in KNOWN_DOCSTRING_PROBLEMS}
    assert not new, "docstrings griffe cannot parse (numpy style):\n" + "\n".join(
        f"{k}: {'; '.join(v)}" for k, v in sorted(new.items())
    )
    assert modules, "no ::: blocks found in reference/api.md"


# --------------------------------------------------------------------------- the getting-started commands
GETTING_STARTED = DOCS / "getting-started.md"
#: a number of the page agrees with the run when |run - page| <= REL * |page| + one unit of its last digit
REL = 1e-3
#: numbers below this on the page (force-check residuals) only have to stay below it in the run
ROUNDOFF = 1e-9
_NUMBER = re.compile(r"(?<![\w.])[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?(?![\w.])")


def console_blocks(text: str) -> list[tuple[str, str]]:
    """``(command, expected output)`` of every ``$ ...`` line of the page's fenced ``console`` blocks."""
    pairs: list[tuple[str, str]] = []
    for block in re.findall(r"^```console\n(.*?)^```", text, flags=re.M | re.S):
        for chunk in re.split(r"^\$ ", block, flags=re.M)[1:]:
            cmd, _, out = chunk.partition("\n")
            pairs.append((cmd.strip(), out))
    return pairs


def run_console(pairs: list[tuple[str, str]], cwd: Path, timeout: float = 300) -> list[str]:
    """Run the commands in one bash (variables carry over, ``set -e``) in ``cwd``; the stdout of each."""
    marker = "@@demcg-docs-command@@"
    script = ["set -e", "export COLUMNS=100"]
    for cmd, _ in pairs:
        script += [f"echo {marker}", cmd]
    env = dict(os.environ, COLUMNS="100", TERM="dumb", MPLBACKEND="Agg")
    proc = subprocess.run(["bash", "-c", "\n".join(script)], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)
    assert proc.returncode == 0, f"a getting-started command failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc.stdout.split(marker + "\n")[1:]


def page_numbers(text: str) -> list[str]:
    """The numbers of a command's output, path-like words (with a '/') left out."""
    return [m for word in text.split() if "/" not in word for m in _NUMBER.findall(word)]


def _decimals(s: str) -> int:
    mant = s.lower().split("e")[0]
    return len(mant.split(".")[1]) if "." in mant else 0


def _agree(page: str, run: str) -> bool:
    a, b = float(page), float(run)
    if re.fullmatch(r"[-+]?\d+", page):  # counts (particles, contacts, points, bins): exactly
        return a == b
    if abs(a) < ROUNDOFF:
        return abs(b) < ROUNDOFF
    exp = int(page.lower().split("e")[1]) if "e" in page.lower() else 0
    return abs(a - b) <= REL * abs(a) + 10.0 ** (exp - _decimals(page))


def test_getting_started_commands_reproduce_the_page(tmp_path: Path) -> None:
    """The ``console`` blocks of getting-started.md, run as written (bash, COLUMNS=100) in a temporary folder,
    print the numbers the page shows (integers exactly; others within REL = 0.1 % plus one unit of the last
    digit shown, e.g. R^2 = 0.9851 to +-0.0011; force residuals only below 1e-9) and write the files the
    page lists."""
    text = GETTING_STARTED.read_text(encoding="utf-8")
    pairs = console_blocks(text)
    cmds = [c for c, _ in pairs]
    assert any(c.startswith("demcg demo") for c in cmds), cmds
    for needed in ("demcg info", "demcg profile", "demcg fit bagnold"):
        assert any(c.startswith(needed) for c in cmds), f"getting-started.md has no `$ {needed}` command"
    t0 = time.perf_counter()
    outputs = run_console(pairs, tmp_path)
    elapsed = time.perf_counter() - t0
    assert len(outputs) == len(pairs)
    checked = 0
    for (cmd, expected), got in zip(pairs, outputs, strict=True):
        want, have = page_numbers(expected), page_numbers(got)
        assert len(want) == len(have), (
            f"`{cmd}`: the page shows {len(want)} numbers, the run printed {len(have)}:\n{got}")
        bad = [(w, h) for w, h in zip(want, have, strict=True) if not _agree(w, h)]
        assert not bad, f"`{cmd}`: numbers differ from the page (page, run): {bad}\n{got}"
        checked += len(want)
        for name in re.findall(r"^\s*wrote (\S+)", expected, flags=re.M) + re.findall(
                r"^plot: (\S+)", expected, flags=re.M):
            f = tmp_path / name
            assert f.is_file() and f.stat().st_size > 0, f"`{cmd}` did not write {name}"
    assert checked >= 40, checked
    demo = [c for c in cmds if c.startswith("demcg demo")][0]
    outdir = tmp_path / demo.split("-o")[1].split()[0]
    for name in ("profile_y.csv", "raw_particles_y.csv", "bagnold_fit.json", "map.pvd", "map_time_average.vti"):
        assert name in text and (outdir / name).is_file(), name
    # about 25 s with numba's cache warm on an idle 2-core machine (the first run after an engine change
    # recompiles); no wall-clock assertion, run_console's timeout bounds it
    print(f"getting-started commands: {elapsed:.1f} s")


def test_console_number_comparison() -> None:
    """The comparison used above is not vacuous: it catches a changed digit, a missing number, a path."""
    assert page_numbers("R^2 0.9851 wrote gs/map_4.25.vti 27.623 ± 0.57 3.64e-11") == [
        "2", "0.9851", "27.623", "0.57", "3.64e-11"]
    assert _agree("0.9851", "0.9861") and not _agree("0.9851", "0.9875")
    assert _agree("27.623", "27.640") and not _agree("27.623", "27.70")
    assert _agree("3.64e-11", "9.9e-10") and not _agree("3.64e-11", "2e-9")
    assert _agree("5e-05", "5e-05") and not _agree("5e-05", "7e-05")
    assert _agree("1371", "1371") and not _agree("1371", "1372")
    pairs = console_blocks("x\n```console\n$ echo 1\n1\n$ echo 2 3\n2 3\n```\n")
    assert pairs == [("echo 1", "1\n"), ("echo 2 3", "2 3\n")]
