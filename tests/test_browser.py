"""The workbench as a person uses it: JupyterLab in a real browser (Debian's chromium driven by
Playwright).

One JupyterLab server (127.0.0.1, a free port, empty token, temp dirs for the run folder,
workspaces, settings and Jupyter's config/runtime) serves copies of notebooks 01-06. Each is
opened in its own workspace and run with Run > Run All Cells; the test waits until every code
prompt is numbered and the kernel is idle, and fails on any error or stderr output. Then the
editors are driven with the mouse: the segment dropdown and the range slider of 02 (including a
collapsed period, which must be refused), a slider, an event-type box and a source box of 03.
The stats text, the figure and the YAML must change as they should. Screenshots go to the
test's temp dir and are named in every failure message.

Two more readers' views, from the session's modern run: the cruise-report section
(``report/calibration.html``) and three pages of the documentation site, each opened from disk
with the network off (no console error, no failed request, the figures decoded, the math
typeset).

Skips (one line) where Playwright or chromium is missing; ``.ci/run`` (CI=true) installs them
and fails if this module was skipped. Playwright's own browser download is never used.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest
from _browser_env import BROWSER_NOTEBOOKS, CHROMIUM, browser_skip_reason

ROOT = Path(__file__).resolve().parents[1]
NB_DIR = ROOT / "notebooks"
NOTEBOOKS = BROWSER_NOTEBOOKS
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
RUN_TIMEOUT_S = 240  # one notebook, Run All to idle kernel (p10 sample on a loaded 2-core box)


_REASON = browser_skip_reason()
if _REASON:
    pytest.skip(f"browser test skipped: {_REASON}", allow_module_level=True)

from playwright.sync_api import sync_playwright  # noqa: E402


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _write_settings(settings: Path) -> None:
    """No news or update checks (no network), all cells rendered (no windowing)."""
    files = {
        "@jupyterlab/apputils-extension/notification.jupyterlab-settings":
            {"fetchNews": "false", "checkForUpdates": False},
        "@jupyterlab/notebook-extension/tracker.jupyterlab-settings": {"windowingMode": "none"},
        "@jupyterlab/docmanager-extension/plugin.jupyterlab-settings": {"autosave": False},
    }
    for rel, obj in files.items():
        p = settings / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(obj))


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """A JupyterLab server on copies of the notebooks: (base url, temp dir)."""
    tmp = tmp_path_factory.mktemp("browser")
    dirs = {k: tmp / k for k in ("lab", "runs", "workspaces", "settings", "config", "data", "runtime")}
    for d in dirs.values():
        d.mkdir()
    for name in NOTEBOOKS:
        shutil.copy(NB_DIR / f"{name}.ipynb", dirs["lab"])
    _write_settings(dirs["settings"])
    port = _free_port()
    env = dict(os.environ, ADCPKIT_RUNS_DIR=str(dirs["runs"]), JUPYTER_CONFIG_DIR=str(dirs["config"]),
               JUPYTER_DATA_DIR=str(dirs["data"]), JUPYTER_RUNTIME_DIR=str(dirs["runtime"]),
               PYTHONPATH=os.pathsep.join([str(ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p]),
               JUPYTER_PLATFORM_DIRS="1")
    env.pop("MPLBACKEND", None)  # the kernel's inline backend, as a person gets it
    cmd = [sys.executable, "-m", "jupyterlab", "--no-browser", f"--ServerApp.port={port}",
           "--ServerApp.ip=127.0.0.1", "--IdentityProvider.token=", "--ServerApp.password=",
           "--ServerApp.port_retries=0", f"--ServerApp.root_dir={dirs['lab']}",
           f"--LabApp.workspaces_dir={dirs['workspaces']}",
           f"--LabApp.user_settings_dir={dirs['settings']}", "--LabApp.news_url=",
           "--ServerApp.open_browser=False"]
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        cmd.append("--allow-root")
    log = open(tmp / "jupyterlab.log", "w")
    proc = subprocess.Popen(cmd, cwd=str(dirs["lab"]), env=env, stdout=log, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}/"
    deadline = time.monotonic() + 90
    while True:
        try:
            with urllib.request.urlopen(url + "api/status", timeout=2):
                break
        except OSError:
            if proc.poll() is not None or time.monotonic() > deadline:
                proc.kill()
                log.close()
                pytest.fail(f"JupyterLab did not start; see {tmp / 'jupyterlab.log'}:\n"
                            + (tmp / "jupyterlab.log").read_text()[-2000:])
            time.sleep(0.3)
    yield url, tmp
    proc.terminate()
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    log.close()


@pytest.fixture(scope="module")
def browser():
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield b
        b.close()


class Notebook:
    """One notebook open in its own JupyterLab workspace in a chromium page."""

    def __init__(self, browser, lab, name: str, *, width: int = 1280):
        self.url, self.tmp = lab
        self.name = name
        self.page = browser.new_page(viewport={"width": width, "height": 900}, device_scale_factor=1)
        self.page.set_default_timeout(60_000)
        self.n_shots = 0
        ws = name.split("_")[0]
        self.page.goto(f"{self.url}lab/workspaces/nb{ws}/tree/{name}.ipynb?reset")
        self.page.wait_for_selector(".jp-NotebookPanel .jp-CodeCell")
        self._wait_kernel_idle(120)  # a kernel starts slowly on a loaded CI machine
        # the committed metadata is what JupyterLab writes: opening does not modify the notebook
        self.page.wait_for_timeout(500)
        dirty = self.page.locator(".lm-DockPanel-tabBar .lm-TabBar-tab.jp-mod-dirty").count()
        self.check(dirty == 0, "opening the notebook marked it modified (kernelspec/language_info)")

    # ---- evidence
    def shot(self, label: str) -> Path:
        self.n_shots += 1
        path = self.tmp / f"{self.name}_{self.n_shots:02d}_{label}.png"
        self.page.screenshot(path=str(path), full_page=False)
        return path

    def check(self, cond, label: str, detail: str = "") -> None:
        """Assert `cond`; on failure save a screenshot and name it in the message."""
        if not cond:
            path = self.shot(label.replace(" ", "_")[:40])
            raise AssertionError(f"{self.name}: {label}. {detail}\nscreenshot: {path}")

    # ---- kernel and cells
    def _kernel_state(self) -> str | None:
        with urllib.request.urlopen(self.url + "api/sessions", timeout=5) as r:
            sessions = json.loads(r.read())
        for s in sessions:
            if s.get("path", "").endswith(f"{self.name}.ipynb"):
                return s["kernel"]["execution_state"]
        return None

    def _wait_kernel_idle(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while self._kernel_state() != "idle":
            if time.monotonic() > deadline:
                self.check(False, "kernel not idle", f"state {self._kernel_state()!r} after {timeout_s} s")
            time.sleep(0.5)

    def run_all(self) -> float:
        """Run > Run All Cells; wait for every prompt numbered and the kernel idle; seconds."""
        t0 = time.monotonic()
        self.page.click(".jp-NotebookPanel .jp-Cell")  # focus the notebook
        self.page.click("li.lm-MenuBar-item:has-text('Run')")
        self.page.click(".lm-Menu li.lm-Menu-item:has(.lm-Menu-itemLabel:text-is('Run All Cells'))")
        js = """() => {
            const cells = [...document.querySelectorAll('.jp-NotebookPanel .jp-CodeCell')];
            const ind = document.querySelector('.jp-Notebook-ExecutionIndicator');
            return cells.length > 0 && cells.every(c =>
                /^\\[\\d+\\]:$/.test(c.querySelector('.jp-InputPrompt').textContent.trim()))
                && (!ind || ind.getAttribute('data-status') === 'idle');
        }"""
        try:
            self.page.wait_for_function(js, timeout=RUN_TIMEOUT_S * 1000, polling=500)
        except Exception as err:  # playwright TimeoutError
            prompts = self.page.locator(".jp-NotebookPanel .jp-CodeCell .jp-InputPrompt").all_inner_texts()
            self.check(False, "Run All did not finish", f"prompts {prompts}; {type(err).__name__}")
        self._wait_kernel_idle(30)
        return time.monotonic() - t0

    def output_texts(self, mime: str) -> list[str]:
        return self.page.locator(f".jp-OutputArea-output[data-mime-type='{mime}']").all_inner_texts()

    def assert_clean_outputs(self) -> None:
        errors = self.output_texts("application/vnd.jupyter.stderr")
        self.check(not errors, "error or stderr output", "\n---\n".join(t[:1500] for t in errors))
        plain = "\n".join(self.output_texts("text/plain"))
        self.check("PosixPath(" not in plain, "a list of paths was echoed", plain[:1500])

    # ---- widgets
    def text(self, selector: str) -> str:
        return self.page.locator(selector).first.inner_text().replace("\xa0", " ")

    def src(self, selector: str) -> str:
        return self.page.locator(selector).first.get_attribute("src") or ""

    def wait_change(self, selector: str, before: str, label: str, *, attr: str | None = None) -> str:
        """Wait until the text (or attribute) of `selector` differs from `before`."""
        get = (lambda: self.src(selector)) if attr == "src" else (lambda: self.text(selector))
        deadline = time.monotonic() + 30
        while (now := get()) == before:
            if time.monotonic() > deadline:
                self.check(False, f"{label} did not change", f"{selector} still {before[:300]!r}")
            time.sleep(0.2)
        return now

    def drag(self, handle: str, track: str, fraction: float) -> None:
        """Drag a slider handle by `fraction` of its track's width (negative: to the left)."""
        h = self.page.locator(handle).first
        h.scroll_into_view_if_needed()
        hb, tb = h.bounding_box(), self.page.locator(track).first.bounding_box()
        x, y = hb["x"] + hb["width"] / 2, hb["y"] + hb["height"] / 2
        self.page.mouse.move(x, y)
        self.page.mouse.down()
        for k in range(1, 6):
            self.page.mouse.move(x + fraction * tb["width"] * k / 5, y)
        self.page.mouse.up()

    def close(self) -> None:
        self.page.close()


def _numbers(text: str) -> list[float]:
    return [float(v) for v in re.findall(r"-?\d+(?:\.\d+)?", text)]


def _yaml(nb: Notebook, selector: str) -> dict:
    import yaml

    return yaml.safe_load(nb.text(selector))["notebook_parameters"]


@pytest.fixture(scope="module")
def notebooks(browser, lab):
    opened: dict[str, Notebook] = {}
    yield opened
    for nb in opened.values():
        nb.close()


def _run(notebooks, browser, lab, name, **kw) -> Notebook:
    nb = notebooks[name] = Notebook(browser, lab, name, **kw)
    nb.run_all()
    nb.shot("after_run_all")
    nb.assert_clean_outputs()
    return nb


def _clipped(nb: Notebook, ed: str) -> list[str]:
    """Readouts, labels and check-box texts of an editor whose text does not fit, and the
    editor itself when it is wider than the notebook."""
    return nb.page.evaluate("""(ed) => {
        const out = [];
        for (const e of document.querySelectorAll(ed + ' .widget-readout, ' + ed + ' .widget-label, '
                                                  + ed + ' .widget-checkbox label'))
            if (e.scrollWidth > e.clientWidth + 1) out.push(e.innerText);
        const box = document.querySelector(ed);
        if (box.scrollWidth > box.clientWidth + 1) out.push('editor wider than the notebook');
        return out; }""", ed)


def _assert_rendered_table(nb: Notebook, text: str) -> None:
    """A table shown as a rendered (HTML) DataFrame, not as printed text."""
    tables = nb.page.locator(".jp-OutputArea-output[data-mime-type='text/html'] table")
    found = [t for t in tables.all_inner_texts() if text in t.replace("\xa0", " ")]
    nb.check(len(found) == 1, f"no rendered table with {text!r}", f"{tables.count()} HTML tables")


def test_01_runs_clean(notebooks, browser, lab):
    nb = _run(notebooks, browser, lab, "01_load_and_heading")
    nb.check(nb.page.locator(".jp-OutputArea-output img").count() >= 1, "no heading figure shown")
    notebooks.pop("01_load_and_heading").close()


def test_02_runs_and_its_editor_responds(notebooks, browser, lab):
    nb = _run(notebooks, browser, lab, "02_bottom_track")
    _assert_rendered_table(nb, "φ (deg)")
    ed = ".adcpkit-bt-editor"
    nb.page.locator(ed).scroll_into_view_if_needed()
    stats, yml, img = nb.text(".adcpkit-bt-stats"), nb.text(".adcpkit-bt-yaml"), nb.src("img.adcpkit-bt-figure")
    nb.check(stats.startswith("segment ") and img.startswith("blob:"), "editor not rendered", stats)
    segs0 = _yaml(nb, ".adcpkit-bt-yaml")["02_bottom_track"]["segments"]
    clipped = _clipped(nb, ed)
    nb.check(not clipped, "clipped readouts or labels", str(clipped))
    # the figure is sharp: the PNG holds at least twice the displayed pixels
    natural, shown = nb.page.locator("img.adcpkit-bt-figure").evaluate(
        "e => [e.naturalWidth, e.getBoundingClientRect().width]")
    nb.check(natural >= 1.9 * shown > 0, "figure not rendered at the pixel ratio", f"{natural} px for {shown}")

    # the segment dropdown: pick the second segment
    sel = nb.page.locator(".adcpkit-bt-segment select")
    sel.select_option(index=1)
    label = sel.evaluate("e => e.options[e.selectedIndex].textContent").replace("\xa0", " ")
    m = re.search(r"segment (\d+)", label)
    nb.check(m is not None, "the dropdown has no segment options", repr(label))
    n = int(m.group(1))
    stats = nb.wait_change(".adcpkit-bt-stats", stats, "stats after the segment choice")
    nb.check(stats.startswith(f"segment {n},"), "stats do not follow the dropdown", stats)
    img = nb.wait_change("img.adcpkit-bt-figure", img, "figure after the segment choice", attr="src")
    nb.check(nb.text(".adcpkit-bt-yaml") == yml, "choosing a segment changed the YAML")
    nb.shot("segment_chosen")

    # the range slider: move the start a third of the way in
    i = [k for k, s in enumerate(segs0)][1]
    slider = ".adcpkit-bt-time_range"
    nb.drag(f"{slider} .noUi-handle-lower", f"{slider} .noUi-target", 0.33)
    stats = nb.wait_change(".adcpkit-bt-stats", stats, "stats after the range slider")
    yml = nb.wait_change(".adcpkit-bt-yaml", yml, "YAML after the range slider")
    img = nb.wait_change("img.adcpkit-bt-figure", img, "figure after the range slider", attr="src")
    segs1 = _yaml(nb, ".adcpkit-bt-yaml")["02_bottom_track"]["segments"]
    readout = _numbers(nb.text(f"{slider} .widget-readout"))
    nb.shot("range_narrowed")
    nb.check(segs1[i][0] > segs0[i][0] and segs1[i][1] == pytest.approx(segs0[i][1], abs=1e-4),
             "the YAML period did not narrow", f"{segs0[i]} -> {segs1[i]}")
    nb.check(readout == pytest.approx(segs1[i], abs=1e-4), "YAML and slider readout disagree",
             f"{readout} vs {segs1[i]}")
    nb.check(f"dday {segs1[i][0]:.4f}" in stats and "refit" in stats, "stats do not show the new period", stats)
    nb.check(segs1[:i] + segs1[i + 1:] == segs0[:i] + segs0[i + 1:], "other segments' periods changed")

    # collapse the period (the end handle onto the start): refused, visibly, YAML unchanged
    nb.drag(f"{slider} .noUi-handle-upper", f"{slider} .noUi-target", -1.0)
    refused = nb.wait_change(".adcpkit-bt-refused", "", "refusal message")
    nb.shot("collapsed_period_refused")
    nb.check("refused" in refused and nb.page.locator(".adcpkit-bt-refused").is_visible(),
             "no visible refusal", refused)
    nb.check(nb.text(".adcpkit-bt-yaml") == yml, "a collapsed period reached the YAML", nb.text(".adcpkit-bt-yaml"))
    nb.page.wait_for_function(
        "([s, v]) => document.querySelector(s).innerText.includes(v)",
        arg=[f"{slider} .widget-readout", f"{segs1[i][0]:.4f}"], timeout=10_000)


def test_03_runs_and_its_editor_responds(notebooks, browser, lab):
    nb = _run(notebooks, browser, lab, "03_water_track", width=1100)
    _assert_rendered_table(nb, "no attitude gaps")
    ed = ".adcpkit-wt-editor"
    nb.page.locator(ed).scroll_into_view_if_needed()
    nb.shot("editor")
    stats, img = nb.text(".adcpkit-wt-stats"), nb.src("img.adcpkit-wt-figure")
    p0 = _yaml(nb, ".adcpkit-wt-yaml")["03_water_track"]
    nb.check("points kept" in stats and img.startswith("blob:"), "editor not rendered", stats)

    # at 1100 px with the file browser open nothing is clipped
    clipped = _clipped(nb, ed)
    nb.check(not clipped, "clipped readouts or labels", str(clipped))
    sidebar = nb.page.locator("#jp-left-stack").is_visible()
    nb.check(sidebar, "the file browser is not open (layout not tested with it)")

    # a slider: clip_ph down
    s = ".adcpkit-wt-clip_ph"
    nb.drag(f"{s} .noUi-handle", f"{s} .noUi-target", -0.5)
    stats1 = nb.wait_change(".adcpkit-wt-stats", stats, "stats after the clip_ph slider")
    img = nb.wait_change("img.adcpkit-wt-figure", img, "figure after the clip_ph slider", attr="src")
    p1 = _yaml(nb, ".adcpkit-wt-yaml")["03_water_track"]
    readout = _numbers(nb.text(f"{s} .widget-readout"))[0]
    nb.shot("clip_ph_moved")
    nb.check(p1["clip_ph"] < p0["clip_ph"] and p1["clip_ph"] == pytest.approx(readout),
             "YAML clip_ph does not follow the slider", f"{p0['clip_ph']} -> {p1['clip_ph']}, readout {readout}")
    kept = lambda t: [int(a) for a in re.findall(r"(\d+) of \d+ points kept", t)]  # noqa: E731
    total = lambda t: [int(a) for a in re.findall(r"\d+ of (\d+) points kept", t)]  # noqa: E731
    nb.check(kept(stats1)[0] < kept(stats)[0], "fewer points should be kept", f"{stats}\n->\n{stats1}")

    # an event-type box: no right turns
    nb.page.locator(".adcpkit-wt-updn_2 input").click()
    stats2 = nb.wait_change(".adcpkit-wt-stats", stats1, "stats after the event-type box")
    img = nb.wait_change("img.adcpkit-wt-figure", img, "figure after the event-type box", attr="src")
    p2 = _yaml(nb, ".adcpkit-wt-yaml")["03_water_track"]
    nb.check(p2.get("updn") == [1, -1, -2], "YAML updn does not follow the box", str(p2))
    nb.check(total(stats2)[0] < total(stats1)[0] and "updn in [1, -1, -2]" in stats2,
             "stats do not follow the event-type box", stats2)

    # a source box: no model headings
    box = nb.page.locator(".adcpkit-wt-source_2 input")
    nb.check(box.count() == 1, "no 'model (2)' source box on p10")
    box.click()
    stats3 = nb.wait_change(".adcpkit-wt-stats", stats2, "stats after the source box")
    nb.wait_change("img.adcpkit-wt-figure", img, "figure after the source box", attr="src")
    p3 = _yaml(nb, ".adcpkit-wt-yaml")["03_water_track"]
    nb.shot("source_box")
    nb.check(p3.get("source_max") == 1, "YAML source_max does not follow the box", str(p3))
    nb.check("source <= 1" in stats3 and total(stats3)[0] < total(stats2)[0],
             "stats do not follow the source box", stats3)
    warn_lines = [ln for ln in stats3.splitlines() if ln.startswith("warning:")]
    nb.check(len(warn_lines) == len(set(warn_lines)), "a warning is shown twice", stats3)


def test_04_runs_clean(notebooks, browser, lab):
    nb = _run(notebooks, browser, lab, "04_final_rotation")
    _assert_rendered_table(nb, "check: rotated cruise")
    nb.check(nb.page.locator(".jp-OutputArea-output img").count() >= 1, "no calibration_check figure")
    summary = json.loads((Path(lab[1]) / "runs" / "p10sim" / "summary.json").read_text())
    nb.check(abs(summary["check_phase_deg"]) < 3 * summary["check_phase_se_deg"], "check phase not ~0")


def test_05_runs_clean(notebooks, browser, lab):
    """Notebook 05 as committed, on the run folder of 01-04: both figures shown."""
    nb = _run(notebooks, browser, lab, "05_offset_and_depth")
    nb.check(nb.page.locator(".jp-OutputArea-output img").count() >= 2, "no offset or by-depth figure shown")
    notebooks.pop("05_offset_and_depth").close()


def test_06_runs_clean(notebooks, browser, lab):
    """Notebook 06 as committed (every run folder under the runs dir: the p10 run of 01-05):
    the history table rendered and its figure shown."""
    nb = _run(notebooks, browser, lab, "06_calibration_history")
    _assert_rendered_table(nb, "cruise_id")
    nb.check(nb.page.locator(".jp-OutputArea-output img").count() >= 1, "no calibration-history figure shown")
    notebooks.pop("06_calibration_history").close()


# ---------------------------------------------------------------------------------------------
# the cruise-report section (adcpkit report) opened in chromium as a reader opens it: a file
# ---------------------------------------------------------------------------------------------

def _page_problems(page) -> list[str]:
    """Collect console errors, page errors and failed requests of `page` (filled as it loads)."""
    problems: list[str] = []
    page.on("console", lambda m: problems.append(f"console {m.type}: {m.text}") if m.type == "error" else None)
    page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
    page.on("requestfailed", lambda r: problems.append(f"request failed: {r.url} ({r.failure})"))
    return problems


def test_report_html_opens_offline(browser, modern_run, tmp_path):
    """report/calibration.html of a run, opened from disk with every network request refused:
    no console error, no failed request, every figure decoded (naturalWidth > 0) and as many as
    the run folder has, Tables 3 and 4 rendered. A full-page screenshot is kept in tmp_path."""
    from adcpkit.report.section_text import FIGURES

    _, run_dir, _ = modern_run
    html = run_dir / "report" / "calibration.html"
    context = browser.new_context(viewport={"width": 1000, "height": 900}, offline=True)
    page = context.new_page()
    problems = _page_problems(page)
    requests: list[str] = []
    page.on("request", lambda r: requests.append(r.url))
    page.goto(html.as_uri())
    page.wait_for_load_state("load")
    images = page.evaluate("() => [...document.images].map(i => [i.complete, i.naturalWidth, i.alt])")
    shot = tmp_path / "report.png"
    page.screenshot(path=str(shot), full_page=True)
    n_figures = sum((run_dir / "figures" / f"{e.stem}.png").exists() for e in FIGURES)
    assert not problems, f"{problems} (screenshot {shot})"
    assert [u for u in requests if not u.startswith(("file:", "data:"))] == []
    assert len(images) == n_figures and all(done and width > 0 for done, width, _ in images), images
    captions = page.locator("caption").all_inner_texts()
    assert [c.split(".")[0] for c in captions] == ["Table 3", "Table 4"]
    assert page.locator("tbody tr").count() >= 2
    context.close()


# ---------------------------------------------------------------------------------------------
# the documentation site opened offline: MathJax from the build, no CDN, no injected cell
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("page", ["index.html", "api/adcpkit.core.html", "notebooks/03_water_track.html"])
def test_docs_page_reads_offline(browser, docs_site, page, tmp_path):
    """A page of the site opened from disk with the network off: no console error and no
    failed request (MathJax is served from _static, no require.js or widget manager from a
    CDN); on the notebook page the TeX is typeset (MathJax elements, no raw ``\\(`` left) and
    papermill's injected parameters cell (the build machine's temporary run folder) is not
    shown; no development tags ("issue 13 part 4") on the API page."""
    site = docs_site[0]
    context = browser.new_context(viewport={"width": 1100, "height": 900}, offline=True)
    pg = context.new_page()
    problems = _page_problems(pg)
    pg.goto((site / page).as_uri())
    pg.wait_for_load_state("load")
    pg.wait_for_function("() => !window.MathJax || !MathJax.Hub || MathJax.Hub.queue.pending === 0 "
                         "&& MathJax.Hub.queue.running === 0", timeout=60_000, polling=250)
    text = pg.evaluate("() => document.body.innerText")
    shot = tmp_path / (page.replace("/", "_") + ".png")
    pg.screenshot(path=str(shot))
    assert not problems, f"{problems} (screenshot {shot})"
    assert "\\(" not in text and "\\varphi" not in text, shot
    assert not re.search(r"issue \d+ part \d+", text), shot
    if page.startswith("notebooks/"):
        assert pg.locator(".MathJax, .MathJax_SVG").count() > 0, shot
        assert "adcpkit-docs-" not in text and "# Parameters" not in text, shot
    context.close()
