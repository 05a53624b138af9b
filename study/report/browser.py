"""Look at the rendered report in headless Chromium: measure every figure and take screenshots.

The page itself runs no script.  :func:`measure` loads a *copy* of it with one
measuring script appended, lets Chromium lay it out at a given window width and
reads the script's findings back from the dumped DOM:

* per ``<figure>``: its id, displayed box, the discussion paragraph of its
  ``<figcaption>`` (``<p class="discussion">``) and its image -- kind (``png``
  or ``svg``), intrinsic width and displayed width;
* per SVG image: the smallest font size of its text nodes *as displayed*
  (font size in the SVG's user units times displayed width / viewBox width).

:func:`screenshots` writes one viewport screenshot per figure id (the page
scrolled to ``#id``), for looking at the figures one by one.

Command line: ``python -m study.report.browser report/index.html --shots /tmp/shots``.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Sequence
from study.progress import plain_text

__all__ = ["CHROMIUM", "chromium", "measure", "screenshots", "section_screenshot", "results_numbers", "numbers_in", "check", "main"]

#: Smallest text on the page's SVGs [px] and the raster oversampling the report promises.
MIN_TEXT_PX = 9.0
MIN_OVERSAMPLING = 2.0

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
          "--disable-component-update", "--disable-sync", "--no-first-run")

_MEASURE_JS = r"""
<script>
(function () {
  function svgText(src) {
    var comma = src.indexOf(",");
    var head = src.slice(0, comma);
    var body = src.slice(comma + 1);
    return head.indexOf(";base64") >= 0 ? atob(body) : decodeURIComponent(body);
  }
  function minFont(doc, scale) {
    var smallest = null, count = 0;
    var texts = doc.querySelectorAll("text, tspan");
    for (var i = 0; i < texts.length; i++) {
      var node = texts[i];
      if (!node.textContent.trim()) continue;
      var size = null, el = node;
      while (el && el.getAttribute && size === null) {
        var style = el.getAttribute("style") || "";
        var m = /font-size:\s*([\d.]+)px/.exec(style) || /font:[^;]*?([\d.]+)px/.exec(style);
        if (m) size = parseFloat(m[1]);
        else if (el.getAttribute("font-size")) size = parseFloat(el.getAttribute("font-size"));
        el = el.parentNode;
      }
      if (size === null) size = 16;
      count++;
      var shown = size * scale;
      if (smallest === null || shown < smallest) smallest = shown;
    }
    return {min: smallest, count: count};
  }
  var closed = document.querySelectorAll("details");
  for (var d = 0; d < closed.length; d++) closed[d].open = true;
  var out = {width: document.documentElement.clientWidth, height: document.documentElement.scrollHeight,
             scroll_width: document.documentElement.scrollWidth, figures: []};
  var figures = document.querySelectorAll("figure");
  for (var i = 0; i < figures.length; i++) {
    var f = figures[i], r = f.getBoundingClientRect();
    var cap = f.querySelector("figcaption");
    var disc = cap ? cap.querySelector("p.discussion") : null;
    var entry = {id: f.id, top: r.top + window.scrollY, left: r.left, width: r.width, height: r.height,
                 visible: r.width > 0, discussion: disc ? disc.textContent : null,
                 caption: cap ? cap.textContent : null, images: []};
    var imgs = f.querySelectorAll("img");
    for (var k = 0; k < imgs.length; k++) {
      var img = imgs[k], src = img.getAttribute("src") || "";
      var item = {kind: src.indexOf("data:image/svg") === 0 ? "svg" : (src.indexOf("data:image/png") === 0 ? "png" : "other"),
                  natural_width: img.naturalWidth, natural_height: img.naturalHeight,
                  displayed_width: img.getBoundingClientRect().width};
      if (item.kind === "svg") {
        var doc = new DOMParser().parseFromString(svgText(src), "image/svg+xml");
        var svg = doc.documentElement, box = (svg.getAttribute("viewBox") || "").split(/[\s,]+/);
        var userWidth = box.length === 4 ? parseFloat(box[2]) : parseFloat(svg.getAttribute("width"));
        item.view_width = userWidth;
        var fonts = minFont(doc, item.displayed_width / userWidth);
        item.min_font_px = fonts.min;
        item.text_nodes = fonts.count;
      }
      entry.images.push(item);
    }
    out.figures.push(entry);
  }
  var pre = document.createElement("pre");
  pre.id = "report-measurements";
  pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
  if (window.parent !== window) window.parent.postMessage(pre.textContent, "*");
})();
</script>
"""

#: Narrowest window headless Chromium lays a page out in [px]; :func:`measure` shows a page narrower than
#: this in an iframe of that width inside a wider page (a phone is 360-414 px wide).
MIN_WINDOW = 500

_FRAME_PAGE = """<!DOCTYPE html><html><head><meta charset="utf-8"></head><body style="margin:0">
<iframe src="{src}" style="width:{width}px;height:900px;border:0;display:block"></iframe>
<pre id="report-measurements"></pre>
<script>window.addEventListener("message", function (e) {{
  document.getElementById("report-measurements").textContent = e.data; }});</script>
</body></html>"""


def chromium(url: str, *extra: str, profile: str | Path | None = None, timeout: float = 180.0,
             window: tuple[int, int] = (1400, 1000)) -> subprocess.CompletedProcess:
    """Run headless Chromium on ``url`` with ``extra`` flags (e.g. ``--dump-dom``)."""
    if CHROMIUM is None:
        raise FileNotFoundError("Chromium is not installed")
    with tempfile.TemporaryDirectory(prefix="aurv-chromium-") as scratch:
        command = [CHROMIUM, *_FLAGS, f"--user-data-dir={profile or scratch}",
                   f"--window-size={window[0]},{window[1]}", *extra, url]
        return subprocess.run(command, capture_output=True, text=True, timeout=timeout)


def measure(page: str | Path, width: int = 1400) -> dict:
    """Figures of ``page`` as laid out at ``width`` px (see the module docstring); below
    :data:`MIN_WINDOW`, in an iframe of that width.

    Returns
    -------
    dict
        ``{"width", "height", "scroll_width" (> width: the page scrolls sideways), "figures": [{"id", "top",
        "left", "width", "height", "discussion", "caption", "images": [{"kind", "natural_width",
        "displayed_width", "min_font_px", ...}]}]}``.
    """
    page = Path(page)
    text = page.read_text(encoding="utf-8")
    with tempfile.TemporaryDirectory(prefix="aurv-measure-") as scratch:
        copy = Path(scratch) / page.name
        copy.write_text(text.replace("</body>", _MEASURE_JS + "</body>", 1), encoding="utf-8")
        url, window = copy.as_uri(), width
        if width < MIN_WINDOW:
            frame = Path(scratch) / "frame.html"
            frame.write_text(_FRAME_PAGE.format(src=copy.name, width=width), encoding="utf-8")
            url, window = frame.as_uri(), MIN_WINDOW + 200
        result = chromium(url, "--dump-dom", "--virtual-time-budget=10000", "--hide-scrollbars",
                          window=(window, 1000))
    match = re.search(r'<pre id="report-measurements">(.*?)</pre>', result.stdout, re.S)
    if not match:
        raise RuntimeError("the measuring script left no result: " + result.stderr[-1000:])
    import html
    return json.loads(html.unescape(match.group(1)))


def screenshots(page: str | Path, out_dir: str | Path, ids: Sequence[str] | None = None, width: int = 1400,
                found: dict | None = None) -> list[Path]:
    """One PNG per figure, ``out_dir/<id>.png``: the figure's HTML (with the page's stylesheet) alone in a
    box of the width it has on the page at ``width`` (a whole long page is not painted reliably in one
    headless screenshot); ``ids`` default: every figure."""
    page, out_dir = Path(page).resolve(), Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    found = found or measure(page, width)
    text = page.read_text(encoding="utf-8")
    style = re.search(r"<style>(.*?)</style>", text, re.S)
    css = style.group(1) if style else ""
    paths = []
    with tempfile.TemporaryDirectory(prefix="aurv-shot-") as scratch:
        for figure in found["figures"]:
            if not figure["id"] or (ids is not None and figure["id"] not in ids) or not figure["visible"]:
                continue
            match = re.search(r'<figure[^>]*\bid="' + re.escape(figure["id"]) + r'".*?</figure>', text, re.S)
            if not match:
                continue
            box = int(round(figure["width"]))
            mini = Path(scratch) / f"{figure['id']}.html"
            mini.write_text(f'<!DOCTYPE html><html><head><meta charset="utf-8"><style>{css}</style></head>'
                            f'<body style="max-width:none;margin:0;padding:8px!important"><div style="width:{box}px">'
                            f"{match.group(0)}</div></body></html>", encoding="utf-8")
            path = out_dir / f"{figure['id']}.png"
            chromium(mini.as_uri(), f"--screenshot={path}", "--hide-scrollbars", "--virtual-time-budget=5000",
                     window=(box + 60, int(figure["height"]) + 160))
            paths.append(path)
    return paths


_NUMBER = re.compile(r"(?<![\w.])([−-]?\d+(?:\.\d+)?)(?:\s*×\s*10\s*([−-]?\d+))?")


def numbers_in(text: str) -> list[tuple[float, float]]:
    """``(value, half a unit of its last printed digit)`` of every number in ``text`` (``1.5×10−6`` too)."""
    found = []
    for mantissa, exponent in _NUMBER.findall(text or ""):
        mantissa = mantissa.replace("−", "-")
        decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
        power = int(exponent.replace("−", "-")) if exponent else 0
        value = float(mantissa) * 10.0 ** power
        found.append((value, 0.5 * 10.0 ** (power - decimals)))
    return found


def results_numbers(results) -> list[float]:
    """Every number (not a flag) in a loaded results.json, sorted."""
    values = []

    def walk(node):
        if isinstance(node, dict):
            for v in node.values():
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)
        elif isinstance(node, (int, float)) and not isinstance(node, bool):
            values.append(float(node))
    walk(results)
    return sorted(values)


def _present(value: float, tolerance: float, pool: Sequence[float]) -> bool:
    import bisect

    for candidate in (value, -value):
        i = bisect.bisect_left(pool, candidate - tolerance * 1.0001)
        if i < len(pool) and pool[i] <= candidate + tolerance * 1.0001:
            return True
    return False


def check(found: dict, results) -> list[str]:
    """What breaks the report's promises at the measured width: a figure without a discussion holding
    a number of results.json (an integer below 100 does not count: figure numbers, percent levels),
    a raster image with fewer than :data:`MIN_OVERSAMPLING` pixels per displayed pixel, SVG text below
    :data:`MIN_TEXT_PX`."""
    pool = results_numbers(results)
    problems = []
    for figure in found["figures"]:
        name = figure["id"] or "(figure without id)"
        numbers = [(v, t) for v, t in numbers_in(figure.get("discussion") or "")
                   if not (float(v).is_integer() and abs(v) < 100)]
        if not figure.get("discussion"):
            problems.append(f"{name}: no discussion paragraph")
        elif not any(_present(v, t, pool) for v, t in numbers):
            problems.append(f"{name}: no number of results.json in its discussion")
        for image in figure["images"]:
            shown = image.get("displayed_width") or 0.0
            if image["kind"] == "svg":
                if image.get("min_font_px") is not None and image["min_font_px"] < MIN_TEXT_PX - 1e-6:
                    problems.append(f"{name}: SVG text of {image['min_font_px']:.2f} px")
            elif shown and image["natural_width"] < MIN_OVERSAMPLING * shown - 0.5:
                problems.append(f"{name}: {image['natural_width']} px image shown {shown:.0f} px wide")
    return problems


def section_screenshot(page: str | Path, element_id: str, path: str | Path, width: int = 1400) -> Path:
    """A screenshot of the page output (one ``display`` of the notebook) that holds ``element_id``,
    alone under the page's stylesheet at ``width`` (for looking at tables and text)."""
    page, path = Path(page).resolve(), Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = page.read_text(encoding="utf-8")
    style = re.search(r"<style>(.*?)</style>", text, re.S)
    at = text.index(f'id="{element_id}"')
    marker = '<div class="output_area">'
    start = text.rfind(marker, 0, at)
    end = text.find(marker, at)
    fragment = text[start if start >= 0 else at:end if end >= 0 else len(text)]
    with tempfile.TemporaryDirectory(prefix="aurv-section-") as scratch:
        mini = Path(scratch) / "section.html"
        mini.write_text(f'<!DOCTYPE html><html><head><meta charset="utf-8"><style>{style.group(1) if style else ""}'
                        f'</style></head><body style="padding-top:8px!important">{fragment}</body></html>',
                        encoding="utf-8")
        height = int(measure(mini, width)["height"]) + 40
        chromium(mini.as_uri(), f"--screenshot={path}", "--hide-scrollbars", "--virtual-time-budget=5000",
                 window=(width, min(height, 16000)), timeout=300.0)
    return path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m study.report.browser", description=plain_text(__doc__.splitlines()[0]))
    parser.add_argument("page", type=Path)
    parser.add_argument("--width", type=int, default=1400)
    parser.add_argument("--shots", type=Path, default=None, help="write one screenshot per figure here")
    parser.add_argument("--only", nargs="*", default=None, help="figure ids to shoot (default: all)")
    parser.add_argument("--section", nargs="*", default=None, metavar="ID",
                        help="also shoot the page output holding each element id (into --shots)")
    parser.add_argument("--check", type=Path, default=None, metavar="RESULTS_JSON",
                        help="check the page against results.json (exit 1 on a problem)")
    args = parser.parse_args(argv)
    found = measure(args.page, args.width)
    for figure in found["figures"]:
        images = "; ".join(f"{i['kind']} {i['natural_width']}→{i['displayed_width']:.0f} px"
                           + (f", min text {i['min_font_px']:.1f} px" if i.get("min_font_px") else "")
                           for i in figure["images"])
        print(f"{figure['id']:40s} {images}  discussion: {'yes' if figure['discussion'] else 'NO'}")
    print(f"page height {found['height']} px at {found['width']} px"
          + (f"; the page scrolls sideways ({found['scroll_width']} px wide)"
             if found.get("scroll_width", 0) > found["width"] else ""))
    if args.shots and args.section:
        for element_id in args.section:
            print(section_screenshot(args.page, element_id, args.shots / f"section-{element_id}.png", args.width))
    elif args.shots:
        for path in screenshots(args.page, args.shots, args.only, args.width, found):
            print(path)
    if args.check:
        problems = check(found, json.loads(args.check.read_text()))
        for problem in problems:
            print("problem:", problem)
        print(f"{len(found['figures'])} figures checked, {len(problems)} problem(s)")
        return 1 if problems else 0
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
