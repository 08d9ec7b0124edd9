"""The review page (--review): opened in Debian's chromium as a supervisor would (Playwright, from
file://), its escaping, its targets and loops column, and its writing (atomic, a full disk is one
line, nothing left after a failure or an interrupt)."""

from __future__ import annotations

import builtins
import errno
import html
import io
import math
import os
import re
import shutil
import xml.etree.ElementTree as ET
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from pikupiku_usd.cli import main
from pikupiku_usd.errors import LINE_LIMIT, OutputError
from pikupiku_usd.quality import MetricSummary, QualitySummary
from pikupiku_usd.results import RunSummary
from pikupiku_usd.review import ShotReview, TARGETS, outside, shot_figures, write_review
from pikupiku_usd.review._page import page
from pikupiku_usd.review._svg import plot_svg

from builders import CHANNELS, MAP, blocked_stage, openface_csv
from test_write_faults import CODES, IDS, expected, failing_writes, listing  # noqa: F401 (failing_writes: a fixture)
from usd_builders import AnimSpec, sparse_samples, write_stage

CHROMIUM = Path("/usr/bin/chromium")
needs_chromium = pytest.mark.skipif(
    not CHROMIUM.exists(), reason="Debian's chromium is not installed (/usr/bin/chromium; .ci/run installs it with apt)"
)
HOSTILE = "<img src=x onerror=alert(1)>.usda"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def other_stage(path: Path) -> Path:
    """A shot blocked otherwise than :func:`builders.blocked_stage` (other figures, so sorting has something to do)."""
    keys = {0: [0.0, 0.0, 0.0], 10: [0.9, 0.3, 0.0], 70: [0.85, 0.35, 0.0], 80: [0.0, 0.0, 0.0]}
    spec = AnimSpec(path="/Root/Skel/Anim", blend_shapes=CHANNELS, samples=sparse_samples(keys))
    return write_stage(path, animations=[spec], time_codes_per_second=30, frames_per_second=30)


def make_farm(folder: Path) -> Path:
    """A map, its reference and four shots: two good ones, a broken one and one with a hostile name."""
    openface_csv(folder / "ref.csv")
    (folder / "map.yaml").write_text(MAP)
    shots = folder / "shots"
    shots.mkdir()
    blocked_stage(shots / "a.usda")
    other_stage(shots / "c.usda")
    shutil.copy(shots / "a.usda", shots / HOSTILE)
    (shots / "broken.usda").write_text("#usda 1.0\nthis is not usd\n")
    return folder


# --- in the browser ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def reviewed(tmp_path_factory):
    """The batch of :func:`make_farm` on two workers with --review and --review-previews."""
    folder = make_farm(tmp_path_factory.mktemp("farm"))
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        code = main(["batch", "shots", "--out-dir", "out", "--map", "map.yaml", "--jobs", "2", "-q",
                     "--review", "review", "--review-previews"])
    finally:
        os.chdir(cwd)
    assert code == 1  # the broken shot failed; the page is written all the same
    return folder / "review"


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=str(CHROMIUM), args=["--no-sandbox"])
        yield chromium
        chromium.close()


class Opened:
    """The page in a tab, with what the browser said, asked and fetched while it was open."""

    def __init__(self, browser, folder: Path) -> None:
        self.messages: list[tuple[str, str]] = []
        self.dialogs: list[str] = []
        self.requests: list[str] = []
        self.tab = browser.new_page(viewport={"width": 1400, "height": 900})
        self.tab.on("console", lambda m: self.messages.append((m.type, m.text)))
        self.tab.on("pageerror", lambda exc: self.messages.append(("pageerror", str(exc))))
        self.tab.on("dialog", lambda d: (self.dialogs.append(d.message), d.dismiss()))
        self.tab.on("request", lambda r: self.requests.append(r.url))
        self.tab.goto((folder / "index.html").resolve().as_uri())
        self.tab.wait_for_load_state("load")

    def shots(self) -> list[str]:
        return self.tab.eval_on_selector_all("#shots tbody tr td.shot", "cells => cells.map(c => c.firstChild.textContent)")

    def sort_by(self, key: str) -> list[str]:
        self.tab.click(f'th button[data-key="{key}"]')
        return self.shots()


@pytest.fixture
def opened(browser, reviewed):
    page_ = Opened(browser, reviewed)
    yield page_
    page_.tab.close()


@needs_chromium
def test_the_page_opens_from_file_with_no_error_and_every_row_and_image(opened, reviewed):
    assert opened.shots() == [f"shots/{HOSTILE}", "shots/a.usda", "shots/broken.usda", "shots/c.usda"]  # the batch's order
    images = opened.tab.evaluate("Array.from(document.images).map(i => [i.getAttribute('src'), i.complete, i.naturalWidth])")
    thumbs = [src for src, _, _ in images if src.endswith("-thumb.svg")]
    gifs = [src for src, _, _ in images if src.endswith(".gif")]
    assert len(thumbs) == 3 and len(gifs) == 3, images  # every detailed shot: its plot and its preview
    assert all(complete and width > 0 for _, complete, width in images), images
    assert [m for m in opened.messages if m[0] in ("error", "pageerror", "warning")] == []
    root = reviewed.resolve().as_uri() + "/"
    assert opened.requests and all(url.startswith(root) for url in opened.requests), opened.requests  # nothing from outside


@needs_chromium
def test_clicking_a_column_title_sorts_the_rows_worst_first(opened):
    batch_order = opened.shots()
    by_status = opened.sort_by("status")
    assert by_status[0] == "shots/broken.usda" and sorted(by_status) == sorted(batch_order)
    by_trace = opened.sort_by("traceworst")
    values = opened.tab.eval_on_selector_all(
        "#shots tbody tr", "rows => rows.map(r => r.getAttribute('data-sort-traceworst'))"
    )
    detailed = [float(v) for v in values if v is not None]
    assert len(detailed) == 3 and detailed == sorted(detailed, reverse=True)  # the worst first
    assert values[-1] is None and by_trace[-1] == "shots/broken.usda"  # without the figure: last
    assert len(set(detailed)) > 1  # the shots differ, so the order says something
    again = opened.sort_by("traceworst")
    assert again[0] == by_trace[2] and again[2] in by_trace[:2]  # a second click reverses (ties keep the batch's order)
    assert again[-1] == "shots/broken.usda"
    assert opened.sort_by("row") == batch_order
    assert opened.tab.get_attribute('th:has(button[data-key="row"])', "aria-sort") == "ascending"


@needs_chromium
def test_the_broken_shot_shows_its_error_line(opened):
    row = opened.tab.locator("#shots tbody tr.failed")
    assert row.count() == 1
    error = row.locator("td.error").inner_text()
    assert error.startswith("shots/broken.usda: ") and "USD" in error
    assert "\n" not in error.strip() and len(error) <= LINE_LIMIT


@needs_chromium
def test_the_hostile_name_is_text_and_no_script_runs(opened):
    cell = opened.tab.locator("#shots tbody tr td.shot").first
    assert cell.evaluate("c => c.firstChild.textContent") == f"shots/{HOSTILE}"
    assert opened.tab.evaluate("document.querySelectorAll('img[src=\"x\"], img[onerror]').length") == 0
    assert opened.tab.evaluate("document.scripts.length") == 1  # the page's own
    assert opened.dialogs == []


@needs_chromium
def test_a_thumbnail_opens_the_full_plot(opened):
    opened.tab.locator("#shots tbody tr td a:has(img[src$='-thumb.svg'])").first.click()
    opened.tab.wait_for_load_state("load")
    assert opened.tab.url.endswith("-plot.svg")
    assert opened.tab.evaluate("document.documentElement.tagName") == "svg"
    titles = opened.tab.evaluate("Array.from(document.querySelectorAll('text')).map(t => t.textContent)")
    assert any("jawOpen" in t for t in titles)  # the panels' titles: the plot module's


# --- the page's text: escaped, held to the targets -----------------------------------------------

EVIL = '<script>alert("x")</script> & \'quoted\' "name"'


class Tags(HTMLParser):
    """Every start tag with its attributes, and the text inside each ``td``."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, dict]] = []
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))

    def handle_data(self, data):
        self.text.append(data)


def _entry(**figures) -> ShotReview:
    base = {"trace_mean": 0.05, "trace_worst": 0.1, "frozen": 0.07, "frozen_reference": 0.06, "frozen_ratio": 0.07 / 0.06,
            "jerk": 1.0, "twins": 0.9, "twins_reference": 0.95, "loops_mean": None, "loops_worst": None}
    return ShotReview(input="in/a.usda", output="out/a.usda", status="done", figures=base | figures,
                      channels={"trace_worst": "happy:jawOpen"}, plot="<svg/>", thumbnail="<svg/>")


def test_everything_from_files_is_escaped_never_markup():
    entry = ShotReview(
        input=f"in/{EVIL}.usda", output=f"out/{EVIL}.usda", status="done", figures=_entry().figures,
        channels={"trace_worst": f"happy:{EVIL}"}, left=((f"still ({EVIL})", (f"a:{EVIL}",)),), filled=(f"b:{EVIL}",),
        plot="<svg/>", thumbnail="<svg/>",
    )
    failed = ShotReview(input=f"in/{EVIL}2.usda", output="out/x.usda", status="failed", error=f"in/{EVIL}2.usda: {EVIL}")
    text = page([entry, failed], previews=False)
    assert "<script>alert" not in text and EVIL not in text
    parser = Tags()
    parser.feed(text)
    names = {tag for tag, _ in parser.tags}
    assert names <= {"html", "head", "meta", "title", "style", "body", "h1", "p", "dl", "dt", "dd", "table", "thead",
                     "tbody", "tr", "th", "td", "button", "span", "ul", "li", "a", "img", "script"}
    assert [tag for tag, _ in parser.tags].count("script") == 1
    joined = "".join(parser.text)
    for shown in (f"in/{EVIL}.usda", f"out/{EVIL}.usda", f"happy:{EVIL}", f"a:{EVIL}", f"b:{EVIL}", f"in/{EVIL}2.usda: {EVIL}"):
        assert shown in joined  # shown as that text
    links = [a.get("href") or a.get("src") for tag, a in parser.tags if tag in ("a", "img")]
    assert links and all(re.fullmatch(r"\d{3}-(plot|thumb)\.svg", link) for link in links), links  # our names, relative


def test_the_svg_plot_escapes_channel_names(run_summary):
    result = run_summary.results[0]
    import dataclasses

    hostile = dataclasses.replace(result, channel=EVIL, animation=f"/Root/{EVIL}")
    svg = plot_svg([hostile, result])
    root = ET.fromstring(svg)  # well-formed XML
    texts = [t.text for t in root.iter("{http://www.w3.org/2000/svg}text")]
    assert any(EVIL in (t or "") for t in texts)
    assert "<script" not in svg
    assert len(list(root.iter("{http://www.w3.org/2000/svg}polyline"))) == 4  # blocked and detailed, twice


def test_shots_outside_the_targets_are_marked():
    good, bad = _entry(), _entry(trace_worst=0.2, jerk=1.6)
    assert outside(good.figures) == [] and outside(bad.figures) == ["trace_worst", "jerk"]
    text = page([good, bad], previews=False)
    rows = re.findall(r"<tr class=\"done\"[^>]*>.*?</tr>", text)
    assert 'data-sort-outside="0"' in rows[0] and 'data-sort-outside="2"' in rows[1]
    assert rows[0].count('class="num out"') == 0 and rows[1].count('class="num out"') == 2
    assert "1 outside the targets" in text
    # sorting puts the worst first: the larger badness, for a jerk too high or too low alike
    assert TARGETS["jerk"].badness(1.6) > TARGETS["jerk"].badness(1.1) and TARGETS["jerk"].badness(0.5) > TARGETS["jerk"].badness(0.9)
    assert TARGETS["twins"].badness(0.5) > TARGETS["twins"].badness(0.9)


def _summary_with(metrics: dict) -> RunSummary:
    return RunSummary(input=Path("a.usda"), output=Path("b.usda"), animations=(), results=(), untouched=(), frames=0,
                      references=(), quality=QualitySummary(channels=2, metrics=metrics))


def test_a_loops_column_appears_once_the_quality_summary_measures_periodicity():
    trace = MetricSummary(2, 0.05, 0.05, 0.08, "happy:jawOpen")
    figures, _ = shot_figures(_summary_with({"trace_rms_over_range": trace}))
    assert figures["trace_mean"] == 0.05 and figures["loops_mean"] is None
    assert "loops" not in page([_entry()], previews=False)
    loops = MetricSummary(2, 0.55, 0.55, 0.9, "angry:eyeSquintLeft")
    figures, channels = shot_figures(_summary_with({"trace_rms_over_range": trace, "periodicity": loops}))
    assert (figures["loops_mean"], figures["loops_worst"], channels["loops_worst"]) == (0.55, 0.9, "angry:eyeSquintLeft")
    text = page([ShotReview(input="a", output="b", status="done", figures=figures, channels=channels)], previews=False)
    assert 'data-key="loops"' in text and 'data-sort-loops="0.9"' in text and "angry:eyeSquintLeft" in text
    assert outside(figures) == ["loops_mean", "loops_worst"]


def test_frozen_holds_are_held_against_the_take_s():
    trace = MetricSummary(1, 0.05, 0.05, 0.05, "x")
    frozen = MetricSummary(1, 0.2, 0.2, 0.2, "x")
    take = MetricSummary(1, 0.1, 0.1, 0.1, "x")
    figures, _ = shot_figures(_summary_with({"trace_rms_over_range": trace, "frozen_hold_fraction": frozen,
                                             "reference_frozen_fraction": take}))
    assert figures["frozen_ratio"] == pytest.approx(2.0) and "frozen_ratio" in outside(figures)
    still = MetricSummary(1, 0.0, 0.0, 0.0, "x")
    figures, _ = shot_figures(_summary_with({"frozen_hold_fraction": frozen, "reference_frozen_fraction": still}))
    assert math.isinf(figures["frozen_ratio"])  # a take that never freezes: any frozen hold is too many
    assert 'data-sort-frozen="1e308"' in page([_entry(**figures)], previews=False)


# --- writing: one transaction, one line for a full disk, nothing left behind ---------------------


@pytest.fixture(scope="module")
def run_summary(tmp_path_factory):
    from pikupiku_usd.mapping import parse_map
    from pikupiku_usd.pipeline import RunOptions, detail_file

    folder = tmp_path_factory.mktemp("run")
    openface_csv(folder / "ref.csv")
    src = blocked_stage(folder / "blocked.usda")
    return detail_file(src, folder / "detailed.usda", parse_map(MAP, label="map.yaml", base=folder), RunOptions())


@pytest.mark.parametrize("code", CODES, ids=IDS)
def test_a_fault_while_the_page_is_written_is_one_line_and_leaves_nothing(code, tmp_path, failing_writes):
    folder = tmp_path / "review"
    folder.mkdir()
    (folder / "kept.txt").write_text("what was there before")
    before = listing(folder)
    failing_writes(folder, code, budget=2000)
    entries = [_entry(), _entry()]
    entries[1] = ShotReview(**{**entries[1].__dict__, "plot": "<svg>" + "x" * 5000 + "</svg>"})
    with pytest.raises(OutputError) as info:
        write_review(folder, entries)
    assert str(info.value) == expected(folder / "002-plot.svg", code)  # the file that did not fit, by its name
    assert listing(folder) == before  # the earlier files are not left either


def test_an_interrupt_while_the_page_is_written_leaves_nothing(tmp_path, monkeypatch):
    folder = tmp_path / "new" / "review"
    real_open = builtins.open
    opened = []

    def stopping_open(file, mode="r", *args, **kwargs):
        if isinstance(file, (str, os.PathLike)) and Path(file).parent == folder and "w" in mode:
            opened.append(file)
            if len(opened) == 3:
                raise KeyboardInterrupt
        return real_open(file, mode, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", stopping_open)
    monkeypatch.setattr(io, "open", stopping_open)
    with pytest.raises(KeyboardInterrupt):
        write_review(folder, [_entry(), _entry()])
    assert len(opened) == 3
    assert not (tmp_path / "new").exists()  # the folders it made are gone too


def test_the_batch_s_page_on_a_full_disk_is_one_line(capsys, tmp_path, monkeypatch, failing_writes):
    make_farm(tmp_path)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "review").mkdir()
    failing_writes(Path("review"), errno.ENOSPC)  # the page names its files as the command was given them
    code, _, err = run(capsys, "batch", "shots/a.usda", "shots/c.usda", "--out-dir", "out", "--map", "map.yaml",
                       "--jobs", "1", "-q", "--review", "review")
    assert code == 1
    lines = err.strip().splitlines()
    assert lines == [f"pikupiku-usd: error: {expected(Path('review/001-plot.svg'), errno.ENOSPC)}"], err
    assert list((tmp_path / "review").iterdir()) == []
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["a.usda", "c.usda"]  # the shots are written


def test_the_single_file_command_writes_the_page_with_its_output(capsys, tmp_path, monkeypatch):
    make_farm(tmp_path)
    monkeypatch.chdir(tmp_path)
    code, _, err = run(capsys, "shots/a.usda", "o.usda", "--map", "map.yaml", "-q", "--review", "r/page", "--review-previews")
    assert code == 0, err
    files = sorted(p.name for p in (tmp_path / "r" / "page").iterdir())
    assert files == ["001-plot.svg", "001-preview.gif", "001-thumb.svg", "index.html"]
    assert (tmp_path / "r" / "page" / "001-preview.gif").read_bytes()[:6] == b"GIF89a"  # the curves: this shot drives no mesh
    text = (tmp_path / "r" / "page" / "index.html").read_text()
    assert text.count('<tr class="done"') == 1 and "shots/a.usda" in text and 'src="001-preview.gif"' in text
    # a failing run writes nothing, the review folder included
    code, _, err = run(capsys, "shots/broken.usda", "o2.usda", "--map", "map.yaml", "-q", "--review", "r2/page")
    assert code == 1 and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r2").exists() and not (tmp_path / "o2.usda").exists()


def test_a_review_folder_that_is_a_file_is_refused_before_any_work(capsys, tmp_path, monkeypatch):
    make_farm(tmp_path)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "taken").write_text("a file")
    code, _, err = run(capsys, "batch", "shots/a.usda", "--out-dir", "out", "--map", "map.yaml", "-q", "--review", "taken")
    assert code == 1
    assert err.strip() == "pikupiku-usd: error: taken: --review is a file; give a folder (it is created if missing)"
    assert not (tmp_path / "out").exists()
    code, _, err = run(capsys, "batch", "shots/a.usda", "--out-dir", "out", "--map", "map.yaml", "--review-previews")
    assert code == 2 and "give --review REVIEW_DIR too" in err


def test_the_same_batch_gives_the_same_page(capsys, tmp_path, monkeypatch):
    make_farm(tmp_path)
    monkeypatch.chdir(tmp_path)
    pages = []
    for name in ("r1", "r2"):
        code, _, err = run(capsys, "batch", "shots/a.usda", "shots/c.usda", "--out-dir", "out", "--map", "map.yaml",
                           "-q", "--jobs", "1", "--review", name)
        assert code == 0, err
        pages.append(listing(tmp_path / name))
    assert pages[0] == pages[1] and len(pages[0]) == 5


def test_dask_workers_make_the_rows_and_the_batch_writes_the_page(tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed", reason="the dask extra is not installed: pip install -e '.[dask]'")
    from pikupiku_usd.mapping import load_map
    from pikupiku_usd.pipeline import Review, RunOptions, detail_batch

    make_farm(tmp_path)
    monkeypatch.chdir(tmp_path)
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, protocol="tcp", host="127.0.0.1", dashboard_address=None
    ) as cluster:
        summary = detail_batch(["shots"], "out", load_map("map.yaml"), RunOptions(), scheduler=cluster.scheduler_address,
                               review=Review(folder=Path("review")))
    rows = [r.review for r in summary.results]
    assert [r is not None for r in rows] == [True, True, False, True]  # the broken shot has none: its error line instead
    assert all(r.plot is not None and r.figures["trace_mean"] is not None for r in rows if r is not None)
    text = (tmp_path / "review" / "index.html").read_text()
    assert text.count("<tr ") == 4 and text.count('class="error"') == 1
    assert html.escape(str((tmp_path / "shots" / HOSTILE).absolute())) in text  # Dask shots have absolute paths


def test_a_batch_stopped_by_a_signal_writes_no_page(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    script = shutil.which("pikupiku-usd", path=str(Path(sys.executable).parent))
    assert script, "the console script is not installed next to this Python"
    make_farm(tmp_path)
    (tmp_path / "shots" / "broken.usda").unlink()
    for i in range(40):
        shutil.copy(tmp_path / "shots" / "a.usda", tmp_path / "shots" / f"s{i:02d}.usda")
    proc = subprocess.Popen(
        [script, "batch", "shots", "--out-dir", "out", "--map", "map.yaml", "--jobs", "2", "--review", "review"],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120
        while not list((tmp_path / "out").rglob("*.usda")) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert list((tmp_path / "out").rglob("*.usda"))  # the finished shots stay
    assert not (tmp_path / "review").exists()  # no page, no image, no folder
