"""The course site (what ``course build`` writes) opened with no network: formulas typeset, the
executed notebook's widget state rendered, the table of contents complete.

The pages are built from an executed lecture notebook with course.site, as ``course build`` does,
and opened from file:// in a browser context that is offline and refuses every other URL.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from course import notebooks, site

ROOT = Path(__file__).resolve().parents[2]
LECTURE = "notebooks/03_icp.ipynb"  # a lecture with math and one explore() figure


@pytest.fixture(scope="module")
def built(executed, tmp_path_factory):
    out = tmp_path_factory.mktemp("site")
    site.install_assets(out / "static")
    result = executed(LECTURE)
    stem = Path(LECTURE).stem
    site.render(result.notebook, out / f"{stem}.html", site=out)
    site.render(result.notebook, out / f"{stem}-cdn.html", site=out, offline=False)  # the control: needs the internet
    exercises = notebooks.exercise_notebooks()[:1]
    for ex in exercises:
        import nbformat

        site.render(nbformat.read(ex, as_version=4), out / "exercises" / f"{ex.stem}.html", site=out)
    site.write_index(out, [ROOT / LECTURE], exercises)
    return out


@pytest.fixture
def offline(browser):
    context = browser.new_context(offline=True)
    requested: list[str] = []

    def only_files(route):
        if route.request.url.startswith("file://"):
            route.continue_()
        else:
            requested.append(route.request.url)
            route.abort()

    context.route("**/*", only_files)
    page = context.new_page()
    page.errors = []
    page.on("console", lambda m: m.type == "error" and page.errors.append(m.text))
    page.on("pageerror", lambda e: page.errors.append(f"uncaught: {e}"))
    yield page, requested
    context.close()


def _typeset(page) -> int:
    page.wait_for_function("() => window.MathJax && MathJax.Hub && MathJax.Hub.queue.pending === 0 && "
                           "document.querySelectorAll('.MathJax_CHTML').length > 0", timeout=30_000)
    return page.locator(".MathJax_CHTML").count()


def _raw_tex(page) -> list[str]:
    """Markdown text that still shows TeX commands (what a page without MathJax shows)."""
    return page.evaluate(r"""() => [...document.querySelectorAll('.jp-MarkdownOutput p, .jp-MarkdownOutput li, h2')]
        .map(e => e.innerText).filter(t => /\\[a-zA-Z]+|\$[^$]+\$/.test(t))""")


def test_index_lists_the_lectures_and_exercises_with_typeset_math(built, offline):
    page, requested = offline
    page.goto((built / "index.html").as_uri())
    assert _typeset(page) > 0
    lecture = site.contents_of(ROOT / LECTURE)
    text = page.locator("body").inner_text()
    assert lecture.sections and all(s.split("$")[0].strip() in text for s in lecture.sections)
    links = page.eval_on_selector_all("a[href]", "as => as.map(a => a.getAttribute('href'))")
    assert "03_icp.html" in links and "exercises/01_squared_distance.html" in links
    for href in links:  # every link of the table of contents leads to a file that is there
        assert (built / href).exists() or href.endswith(".ipynb"), href
    assert not _raw_tex(page), _raw_tex(page)
    assert not requested and not page.errors, (requested, page.errors)


def test_a_lecture_page_shows_math_and_widgets_offline(built, offline):
    page, requested = offline
    page.goto((built / "03_icp.html").as_uri())
    assert _typeset(page) > 5
    assert not _raw_tex(page), _raw_tex(page)
    # The saved widget state rendered by the widget manager from build/static: the slider and the figure.
    page.locator(".course-explorer .widget-slider").first.wait_for(timeout=30_000)
    img = page.locator(".course-explorer img").first
    assert img.evaluate("i => i.complete && i.naturalWidth > 100")
    assert page.get_by_text("Error displaying widget").count() == 0
    assert not requested, f"the page asked the network for {requested}"
    assert not page.errors, page.errors


def test_the_same_page_with_cdn_links_shows_raw_tex_offline(built, offline):
    """The control: what nbconvert's default pages look like without the internet, and so what the
    tests above would see if the pages did not load their scripts from build/."""
    page, requested = offline
    page.goto((built / "03_icp-cdn.html").as_uri())
    page.wait_for_timeout(3000)
    assert page.locator(".MathJax_CHTML").count() == 0 and _raw_tex(page)
    assert page.locator(".course-explorer .widget-slider").count() == 0
    assert any("jsdelivr" in url for url in requested)
