"""The course as a website (lesson_lib.site): a build from executed notebooks, its contents
page and exercise pages, and a real browser that opens a lesson page and finds its figures
loaded, its formulas typeset by the MathJax the site carries, and its meshcat animation
playing.

The build here takes one lesson (06: figures and an animation) with every exercise; the
command line builds them all (``python -m lesson_lib site``)."""

from __future__ import annotations

import json
import re
import subprocess

import pytest
from test_browser import chromium

from lesson_lib.site import SiteError, build_site, exercise_notebooks, lesson_notebooks

LESSON = "06_receding_horizon"


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    out = tmp_path_factory.mktemp("site") / "html"
    return build_site(out, lessons=["06"])


def test_the_contents_page_links_the_lessons_the_exercises_and_the_references(site):
    index = site.index.read_text()
    assert f'href="lessons/{LESSON}.html"' in index and (site.out / "lessons" / f"{LESSON}.html").is_file()
    for nb in exercise_notebooks():
        assert f'href="exercises/{nb.stem}.html"' in index
        assert (site.out / "exercises" / f"{nb.stem}.html").is_file()
    assert (site.out / "REFERENCES.html").is_file()
    assert site.lessons == [LESSON] and not site.warnings, site.warnings


def test_a_lesson_page_carries_its_executed_figures_and_animation(site):
    page = (site.out / "lessons" / f"{LESSON}.html").read_text()
    images = re.findall(r'<img[^>]*src="\.\./(_images/[^"]+\.png)"', page)
    assert len(images) >= 3
    for rel in images:
        assert (site.out / rel).stat().st_size > 5000  # a real figure, not a placeholder
    assert page.count("<iframe") >= 1 and "MeshCat.Viewer" in page  # the animation, inlined (offline)


def test_an_unknown_lesson_is_a_clear_error(tmp_path):
    with pytest.raises(SiteError, match="no lesson matches 99"):
        build_site(tmp_path / "x", lessons=["99"])


def test_it_replaces_only_a_site_it_built(site, tmp_path):
    """A folder of someone's files is never deleted; an earlier build is."""
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("months of work")
    with pytest.raises(SiteError, match="refusing to replace"):
        build_site(mine, lessons=["00"])
    assert (mine / "thesis.tex").read_text() == "months of work"
    (tmp_path / "file").write_text("x")
    with pytest.raises(SiteError, match="is a file"):
        build_site(tmp_path / "file", lessons=["00"])
    assert (site.out / ".lesson_lib_site").is_file()


def test_every_lesson_is_a_candidate_page():
    assert len(lesson_notebooks()) >= 12 and all(p.suffix == ".ipynb" for p in lesson_notebooks())


HARNESS = """<!doctype html><html><body>
<iframe id="lesson" src="{src}" style="width:1200px;height:900px"></iframe>
<pre id="report">waiting</pre>
<script>
const frame = document.getElementById("lesson");
frame.addEventListener("load", () => setTimeout(() => {{
  const doc = frame.contentDocument;
  const images = Array.from(doc.images);
  const scenes = Array.from(doc.querySelectorAll("iframe")).map((f) => {{
    const v = f.contentWindow && f.contentWindow.viewer;
    if (!v) return {{viewer: false}};
    const a = v.animator;
    return {{viewer: true, canvas: v.renderer.domElement.width, actions: a.actions.length,
             duration: a.duration, time: a.mixer.time}};
  }});
  document.getElementById("report").textContent = JSON.stringify({{
    math: doc.querySelectorAll("span.math, div.math").length,
    typeset: doc.querySelectorAll("mjx-container svg").length,
    mathjax: !!(frame.contentWindow.MathJax && frame.contentWindow.MathJax.version),
    images: images.length,
    loaded: images.filter((i) => i.complete && i.naturalWidth > 0).length,
    scenes: scenes,
  }});
}}, 4000));
</script></body></html>"""


@pytest.mark.skipif(chromium() is None, reason="no Chromium found: apt-get install -y chromium")
def test_a_browser_shows_the_figures_and_plays_the_animation(site, tmp_path):
    """Headless Chromium opens the lesson page (inside a harness page that reads it once it
    has loaded): every figure has decoded, and the meshcat scene has built its viewer, drawn
    into a canvas and advanced its animation's clock."""
    harness = tmp_path / "harness.html"
    harness.write_text(HARNESS.format(src=(site.out / "lessons" / f"{LESSON}.html").as_uri()))
    args = [
        chromium(),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--use-gl=swiftshader",
        "--enable-unsafe-swiftshader",
        "--allow-file-access-from-files",
        "--no-first-run",
        "--disable-background-networking",
        f"--user-data-dir={tmp_path / 'profile'}",
        "--virtual-time-budget=12000",
        "--dump-dom",
        harness.as_uri(),
    ]
    dom = ""
    for _attempt in range(2):  # headless Chromium now and then hangs on exit: once more
        try:
            dom = subprocess.run(args, capture_output=True, text=True, timeout=120).stdout
            break
        except subprocess.TimeoutExpired as exc:
            dom = (exc.stdout or b"").decode(errors="replace") if isinstance(exc.stdout, bytes) else (exc.stdout or "")
    found = re.search(r'<pre id="report">(.*?)</pre>', dom, re.S)
    assert found and found.group(1) != "waiting", dom[-2000:]
    report = json.loads(found.group(1).replace("&quot;", '"'))
    assert report["images"] >= 3 and report["loaded"] == report["images"], report
    # the formulas, typeset by the MathJax copied into the site (no network needed)
    assert site.offline_math and report["mathjax"], report
    assert report["math"] >= 5 and report["typeset"] >= report["math"], report
    scenes = [s for s in report["scenes"] if s.get("viewer")]
    assert scenes, report
    for s in scenes:
        assert s["canvas"] > 0 and s["actions"] > 0 and s["duration"] > 0, s
        assert s["time"] > 0, f"the animation did not play: {s}"
