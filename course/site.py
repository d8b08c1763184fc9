"""The course site that ``course build`` writes: the lecture notebooks executed and rendered, the
exercises rendered, and ``index.html``, the table of contents — math and widgets working offline.

A rendered page needs three scripts: MathJax (the formulas), require.js and the Jupyter widget
manager ``@jupyter-widgets/html-manager`` (the widget state saved in an executed notebook). nbconvert
takes them from CDNs by default, so a page opened without the internet shows raw TeX and empty
widgets. Here they come from the npm registry, pinned by version and by the tarball's sha512 (what
``npm view NAME@VERSION dist.integrity`` prints), fetched once with ``npm pack`` into a cache and
copied into ``build/static/``; the pages point at them with relative links, so the folder works
from a file:// URL, from any web server and in a zip.
"""

from __future__ import annotations

import base64
import fnmatch
import hashlib
import html
import os
import re
import shutil
import subprocess
import sys
import tarfile
import tempfile
from dataclasses import dataclass
from pathlib import Path

import nbformat

__all__ = ["Asset", "ASSETS", "AssetError", "assets_or_cdn", "contents_of", "install_assets", "render", "write_index"]


@dataclass(frozen=True)
class Asset:
    """An npm package, pinned, and the paths inside it that the pages need."""

    package: str
    version: str
    integrity: str  # the registry's dist.integrity: "sha512-" + base64 of the tarball's SHA-512
    keep: tuple[str, ...]  # fnmatch patterns of the paths inside the package (``*`` crosses folders)
    entry: str  # the file the pages load, relative to the asset's folder (query string allowed)

    @property
    def folder(self) -> str:
        return f"{self.package.rsplit('/', 1)[-1]}-{self.version}"

    @property
    def cdn(self) -> str:
        return f"https://cdn.jsdelivr.net/npm/{self.package}@{self.version}/{self.entry}"


MATHJAX = Asset("mathjax", "2.7.9",
                "sha512-NOGEDTIM9+MrsqnjPEjVGNx4q0GQxqm61yQwSK+/5S59i26wId5IC5gNu9/bu8+CCVl5p9G2IHcAl/wJa+5+BQ==",
                # nbconvert's configuration (TeX input, CommonHTML output) and what it loads; not the
                # other output processors, fonts and the unpacked sources (55 of the package's 63 MB)
                ("MathJax.js", "LICENSE", "config/TeX-AMS_CHTML-full.js", "config/Safe.js", "extensions/*", "jax/input/TeX/*",
                 "jax/element/*", "jax/output/CommonHTML/*", "jax/output/PreviewHTML/*", "fonts/HTML-CSS/TeX/woff/*",
                 "localization/en/*"),
                "MathJax.js?config=TeX-AMS_CHTML-full,Safe")
REQUIREJS = Asset("requirejs", "2.3.8",
                  "sha512-7/cTSLOdYkNBNJcDMWf+luFvMriVm7eYxp4BcFCsAX0wF421Vyce5SXP17c+Jd5otXKGNehIonFlyQXSowL6Mw==",
                  ("require.js", "package.json"), "require.js")
WIDGETS = Asset("@jupyter-widgets/html-manager", "1.0.15",
                "sha512-5thBIV6ymNgmPVOHvzx+gGy8ZSKmSazhtGw4/c4xJDVzRhG9PTeQsRjF3FUTopvFi//SABeNz1yp47bCrJ3CQA==",
                # the AMD bundle and the web fonts its CSS names first (not the source maps, the other bundles)
                ("dist/embed-amd.js", "dist/*.woff2", "dist/*.woff", "package.json"), "dist/embed-amd.js")
ASSETS = (MATHJAX, REQUIREJS, WIDGETS)


class AssetError(RuntimeError):
    """A pinned asset could not be had (no npm, no registry, a tarball that does not match its pin)."""


def _integrity(path: Path) -> str:
    return "sha512-" + base64.b64encode(hashlib.sha512(path.read_bytes()).digest()).decode()


def _cache() -> Path:
    base = os.environ.get("COURSE_CACHE") or Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "course"
    return Path(base) / "npm"


def _tarball(asset: Asset) -> Path:
    """The asset's tarball from the cache, or from the npm registry with ``npm pack``; checked against its pin."""
    cache = _cache()
    tgz = cache / f"{asset.folder}.tgz"
    if tgz.exists() and _integrity(tgz) == asset.integrity:
        return tgz
    npm = shutil.which("npm")
    if npm is None:
        raise AssetError(f"npm is not installed, so {asset.package}@{asset.version} cannot be fetched")
    cache.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=cache) as tmp:
        done = subprocess.run([npm, "pack", "--silent", "--pack-destination", tmp, f"{asset.package}@{asset.version}"],
                              capture_output=True, text=True, stdin=subprocess.DEVNULL)
        packed = sorted(Path(tmp).glob("*.tgz"))
        if done.returncode != 0 or not packed:
            last = (done.stderr.strip().splitlines() or ["no tarball"])[-1]
            raise AssetError(f"npm pack {asset.package}@{asset.version} failed: {last}")
        got = _integrity(packed[0])
        if got != asset.integrity:
            raise AssetError(f"{asset.package}@{asset.version}: the tarball's sha512 is {got}, pinned {asset.integrity}")
        packed[0].replace(tgz)
    return tgz


def install_assets(static: Path) -> None:
    """Put every pinned asset into ``static/FOLDER`` (once: a stamp records the integrity installed)."""
    for asset in ASSETS:
        dest = static / asset.folder
        stamp = dest / ".integrity"
        if stamp.exists() and stamp.read_text() == asset.integrity:
            continue
        tgz = _tarball(asset)
        if dest.exists():
            shutil.rmtree(dest)
        with tarfile.open(tgz) as tar:
            members = [m for m in tar.getmembers() if m.isfile() and m.name.startswith("package/")
                       and any(fnmatch.fnmatchcase(m.name[len("package/"):], k) for k in asset.keep)]
            for m in members:
                m.name = m.name[len("package/"):]
            if hasattr(tarfile, "data_filter"):
                tar.extractall(dest, members=members, filter="data")
            else:  # Python < 3.10.12: names were checked above (all under package/)
                tar.extractall(dest, members=members)
        stamp.write_text(asset.integrity)


def render(nb, out: Path, *, site: Path, offline: bool = True) -> None:
    """Write ``nb`` as an HTML page at ``out`` (nbconvert's lab template), loading MathJax, require.js
    and the widget manager from ``site/static`` by relative links (``offline=False``: pinned CDN links)."""
    from nbconvert import HTMLExporter

    def url(asset: Asset) -> str:
        if not offline:
            return asset.cdn
        return Path(os.path.relpath(site / "static" / asset.folder, out.parent)).as_posix() + "/" + asset.entry

    exporter = HTMLExporter(mathjax_url=url(MATHJAX), require_js_url=url(REQUIREJS), widget_renderer_url=url(WIDGETS))
    body, _ = exporter.from_notebook_node(nb)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(body, encoding="utf-8")


@dataclass
class Contents:
    """What a notebook covers: its title (the first ``#`` heading) and its sections (``##`` headings)."""

    title: str
    sections: list[str]


def contents_of(path: Path) -> Contents:
    nb = nbformat.read(path, as_version=4)
    title, sections = path.stem, []
    for cell in nb.cells:
        if cell.cell_type != "markdown":
            continue
        for line in cell.source.splitlines():
            if line.startswith("# ") and title == path.stem:
                title = line[2:].strip()
            elif line.startswith("## "):
                sections.append(line[3:].strip())
    return Contents(title, sections)


_INDEX = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>Line Search Applications — course notebooks</title>
<script type="text/x-mathjax-config">
MathJax.Hub.Config({{tex2jax: {{inlineMath: [['$', '$'], ['\\\\(', '\\\\)']], processEscapes: true}}}});
</script>
<script src="{mathjax}"></script>
<style>
body {{ font-family: system-ui, sans-serif; max-width: 60rem; margin: 2rem auto; padding: 0 1rem; line-height: 1.45; color: #222; }}
h1 {{ font-size: 1.6rem; }} h2 {{ font-size: 1.15rem; margin: 0 0 .3rem; }}
.unit {{ display: grid; grid-template-columns: 1fr 1fr; gap: 1.5rem; border-top: 1px solid #ddd; padding: 1rem 0; }}
.unit ul {{ margin: .3rem 0; padding-left: 1.2rem; font-size: .95rem; }}
.kind {{ font-size: .8rem; text-transform: uppercase; letter-spacing: .05em; color: #666; }}
.links a {{ margin-right: 1rem; }}
</style></head>
<body>
<h1>Line Search Applications — Lecture 6</h1>
<p>Rigid registration of 3D depth scans (the squared distance function and its approximants, gradient descent with
line search, ICP, Gauss–Newton and Newton-type registration) and policy gradients (finite differences,
re-parameterisation, REINFORCE, natural gradients), and the construction that joins them (notebook 09: steepest ascent
in a metric, then a line search). Each lecture notebook below was executed top to bottom; its
controls show the state saved at the end of the run (open the notebook in JupyterLab to move them). Each exercise is
the student version, to download, fill in and check with <code>course check</code>.</p>
{units}
</body></html>
"""


def _tex_html(text: str) -> str:
    """Escape for HTML but keep $…$ for MathJax and turn `code` into <code>."""
    return re.sub(r"`([^`]+)`", r"<code>\1</code>", html.escape(text, quote=False))


def _column(kind: str, contents: Contents | None, page: str, notebook: str) -> str:
    if contents is None:
        return "<div></div>"
    items = "".join(f"<li>{_tex_html(s)}</li>" for s in contents.sections if s.lower() != "see it work")
    return (f'<div><div class="kind">{kind}</div><h2><a href="{page}">{_tex_html(contents.title)}</a></h2>'
            f'<ul>{items}</ul><div class="links"><a href="{page}">page</a><a href="{notebook}" download>notebook</a></div></div>')


def write_index(site: Path, lectures: list[Path], exercises: list[Path], *, offline: bool = True) -> Path:
    """``site/index.html``: one row per lecture number, the lecture and its exercise side by side, each
    with its title, its sections (what it covers) and links to the rendered page and the notebook."""
    by_number: dict[str, dict[str, Path]] = {}
    for kind, paths in (("lecture", lectures), ("exercise", exercises)):
        for p in paths:
            by_number.setdefault(p.name.split("_", 1)[0], {})[kind] = p
    units = []
    for number in sorted(by_number):
        unit = by_number[number]
        lec, ex = unit.get("lecture"), unit.get("exercise")
        units.append('<section class="unit">'
                     + _column("Lecture", contents_of(lec) if lec else None,
                               f"{lec.stem}.html" if lec else "", f"{lec.name}" if lec else "")
                     + _column("Exercise", contents_of(ex) if ex else None,
                               f"exercises/{ex.stem}.html" if ex else "", f"exercises/{ex.name}" if ex else "")
                     + "</section>")
    mathjax = f"static/{MATHJAX.folder}/{MATHJAX.entry}" if offline else MATHJAX.cdn
    out = site / "index.html"
    out.write_text(_INDEX.format(mathjax=mathjax, units="\n".join(units)), encoding="utf-8")
    return out


def assets_or_cdn(site: Path) -> bool:
    """Install the assets into ``site/static``; on failure say so on one line and return False (the
    pages then load the same pinned versions from a CDN and need the internet)."""
    try:
        install_assets(site / "static")
        return True
    except AssetError as exc:
        print(f"warning: {exc}; the pages will load MathJax and the widget manager from the internet", file=sys.stderr)
        return False
