"""The report opens in headless Chromium: every image decodes, no console errors, and
the rendered text holds the sections. A screenshot of the first page is kept under
``out/report_browser/`` (and the test's tmp folder).

Skipped when Debian's ``chromium`` is absent (``.ci/run`` installs it).
"""

from __future__ import annotations

import html as htmllib
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from _report_synth import make_project

from thermid.reports.html import write_report

CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if Path("/usr/bin/chromium").exists()
                                         else None)
pytestmark = pytest.mark.skipif(CHROMIUM is None,
                                reason="chromium not installed (apt-get install chromium)")
OUT = Path(__file__).resolve().parents[1] / "out" / "report_browser"

PROBE = """<script>
window.addEventListener("load", function () {
  var bad = 0, n = document.images.length;
  for (var i = 0; i < n; i++) {
    var im = document.images[i];
    if (!im.complete || im.naturalWidth === 0) { bad++; }
  }
  document.body.setAttribute("data-images", String(n));
  document.body.setAttribute("data-broken-images", String(bad));
  console.log("thermid-console-probe");
});
</script>
</body>"""


def _chromium(tmp: Path, *args: str) -> subprocess.CompletedProcess:
    profile = tmp / f"profile-{len(list(tmp.glob('profile-*')))}"
    profile.mkdir()
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
           "--no-first-run", "--disable-background-networking", "--disable-component-update",
           "--disable-sync", f"--user-data-dir={profile}", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=180, check=False)


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("browser")
    results, lake = make_project(root)
    out = root / "report.html"
    write_report(out, results, lake, root=root)
    return out


def test_report_renders_without_broken_images_or_console_errors(report, tmp_path):
    probe = tmp_path / "probe.html"  # a copy with a load-time image check; the report has no JS
    probe.write_text(report.read_text(encoding="utf-8").replace("</body>", PROBE),
                     encoding="utf-8")
    r = _chromium(tmp_path, "--enable-logging=stderr", "--v=0", "--virtual-time-budget=10000",
                  "--dump-dom", probe.as_uri())
    assert r.returncode == 0, r.stderr[-2000:]
    m = re.search(r'data-images="(\d+)" data-broken-images="(\d+)"', r.stdout)
    assert m, "the load-time image check did not run"
    assert int(m.group(1)) >= 13 and int(m.group(2)) == 0, m.group(0)
    console = [ln for ln in r.stderr.splitlines() if ":CONSOLE" in ln]
    assert any("thermid-console-probe" in ln for ln in console), "console not captured"
    errors = [ln for ln in console if "thermid-console-probe" not in ln]
    assert errors == []


def test_rendered_text_and_first_page_screenshot(report, tmp_path):
    r = _chromium(tmp_path, "--dump-dom", report.as_uri())
    assert r.returncode == 0, r.stderr[-2000:]
    text = htmllib.unescape(re.sub(r"<[^>]+>", " ", re.sub(r"<style.*?</style>", "", r.stdout,
                                                          flags=re.S)))
    text = " ".join(text.split())
    for want in ("thermid validation report", "Summary against the thesis",
                 "cabin air temperature, mean abs. error (held-out)", "meets thesis",
                 "Table 4.1: cabin thermal masses", "Data coverage",
                 "Regenerates thesis Fig. 4.1", "Regenerates thesis Fig. 4.5",
                 "Thesis figures not yet regenerated", "Diagnosis and lineage"):
        assert want in text, want
    shot = tmp_path / "report_first_page.png"
    r = _chromium(tmp_path, "--hide-scrollbars", "--window-size=1280,1600",
                  f"--screenshot={shot}", report.as_uri())
    assert r.returncode == 0 and shot.is_file(), r.stderr[-2000:]
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 10_000
    OUT.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(shot, OUT / "report_first_page.png")
