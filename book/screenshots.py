#!/usr/bin/env python3
"""Screenshots of the built book as a reader sees it, and what does not fit the page.

    python3 book/screenshots.py OUTDIR                    # every toc page, 1280 and 390 px
    python3 book/screenshots.py OUTDIR --pages f16-case3 --widths 1280
    python3 book/screenshots.py OUTDIR --check            # exit 1 if anything is cut

Needs Debian's ``chromium`` (``apt-get install -y chromium``); not used by the
build. Opens every page of ``_toc.yml`` from ``book/_build/html`` (file://,
offline) in headless Chromium at each width, waits for MathJax to typeset,
and writes

* ``OUTDIR/PAGE-WIDTH-K.png``: the whole page cut into tiles of at most
  ``--tile`` px height (K = 1, 2, ...), at device scale 1;
* ``OUTDIR/report.txt`` (and on stdout): per page and width, every element
  whose content is wider than its box (a code block, a table, a display
  equation, an output, a paragraph) and whether it **scrolls** (overflow-x
  auto or scroll: book.css draws the scroll bar) or is **cut** (hidden, or
  spilling out of the column), every inline formula wider than its line, and
  whether the page itself is wider than the window.

It talks to Chromium over the DevTools protocol (tornado's websocket client,
which Jupyter brings), so the page height and the overflows are measured, not
guessed.
"""

from __future__ import annotations

import argparse
import asyncio
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BOOK = Path(__file__).resolve().parent
HTML = Path(os.environ.get("BOOK_HTML", BOOK / "_build" / "html"))

# What does not fit, measured in the page (returns a JSON string).
MEASURE = r"""
(() => {
  const out = {cut: [], scrolls: [], page_width: 0, window: innerWidth};
  const label = (el) => {
    let s = el.tagName.toLowerCase();
    if (el.className && typeof el.className === 'string')
      s += '.' + el.className.trim().split(/\s+/).slice(0, 2).join('.');
    const txt = (el.innerText || el.textContent || '').trim().replace(/\s+/g, ' ');
    return s + ' "' + txt.slice(0, 60) + '"';
  };
  const scrolling = (el) => {
    for (let s = el; s && s !== document.body; s = s.parentElement) {
      const ox = getComputedStyle(s).overflowX;
      if (ox === 'auto' || ox === 'scroll') return true;
    }
    return false;
  };
  const seen = new Set();
  const add = (list, el, extra) => {
    const k = label(el) + extra;
    if (!seen.has(k)) { seen.add(k); list.push(k); }
  };
  // boxes whose content is wider than they are: scrolling, or cut (or spilling)
  const boxes = 'pre, table, mjx-container[display="true"], div.math, .cell_output, .output, ' +
                '.pst-scrollable-table-container, div.highlight, figure, img, p, li';
  for (const el of document.querySelectorAll(boxes)) {
    if (!el.getClientRects().length || el.closest('.bd-sidebar-primary, .bd-sidebar-secondary'))
      continue;
    const over = el.scrollWidth - el.clientWidth;
    if (over <= 2 || el.clientWidth === 0) continue;
    const ox = getComputedStyle(el).overflowX;
    if (ox === 'auto' || ox === 'scroll') add(out.scrolls, el, ` (+${over} px)`);
    else if (!scrolling(el.parentElement)) add(out.cut, el, ` (+${over} px, overflow-x ${ox})`);
  }
  // inline formulas wider than their line (MathJax 3 does not break them)
  for (const el of document.querySelectorAll('mjx-container:not([display="true"])')) {
    if (el.classList.contains('sosvv-wide')) {
      if (el.scrollWidth > el.clientWidth + 2) add(out.scrolls, el, ' (inline, scrolls)');
      continue;
    }
    let box = el.parentElement;
    while (box && getComputedStyle(box).display.startsWith('inline')) box = box.parentElement;
    const w = el.getBoundingClientRect().width;
    if (box && w > box.clientWidth + 2 && !scrolling(box))
      add(out.cut, el, ` (inline, ${Math.round(w)} px on a ${box.clientWidth} px line)`);
  }
  out.page_width = document.documentElement.scrollWidth;
  out.height = Math.ceil(Math.max(document.documentElement.scrollHeight,
                                  document.body.scrollHeight));
  return JSON.stringify(out);
})()
"""

WAIT_MATH = """
new Promise((done) => {
  const t0 = Date.now();
  const tick = () => {
    const mj = window.MathJax;
    if (mj && mj.startup && mj.startup.promise) { mj.startup.promise.then(() => done(true)); return; }
    if (Date.now() - t0 > 15000 || !document.querySelector('.math')) { done(false); return; }
    setTimeout(tick, 100);
  };
  tick();
})
"""


class Browser:
    """A headless Chromium and one page, driven over the DevTools protocol."""

    def __init__(self, chromium: str):
        self.profile = tempfile.mkdtemp(prefix="sosvv-shots-")
        self.proc = subprocess.Popen(
            [chromium, "--headless", "--no-sandbox", "--disable-gpu",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             "--no-first-run", f"--user-data-dir={self.profile}",
             "--remote-debugging-port=0", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.ws = None
        self.next_id = 0
        self.events: list[dict] = []

    async def start(self):
        from tornado.httpclient import AsyncHTTPClient
        from tornado.websocket import websocket_connect

        port_file = Path(self.profile) / "DevToolsActivePort"
        for _ in range(300):
            if port_file.is_file() and port_file.read_text().count("\n") >= 1:
                break
            await asyncio.sleep(0.1)
        else:
            raise SystemExit("screenshots: chromium did not start (no DevToolsActivePort)")
        port = port_file.read_text().split("\n")[0].strip()
        resp = await AsyncHTTPClient().fetch(f"http://127.0.0.1:{port}/json/list")
        pages = [t for t in json.loads(resp.body) if t.get("type") == "page"]
        self.ws = await websocket_connect(pages[0]["webSocketDebuggerUrl"],
                                          max_message_size=1 << 30)
        await self.call("Page.enable")

    async def call(self, method: str, **params):
        self.next_id += 1
        me = self.next_id
        await self.ws.write_message(json.dumps({"id": me, "method": method, "params": params}))
        while True:
            msg = await self.ws.read_message()
            if msg is None:
                raise SystemExit("screenshots: chromium closed the connection")
            d = json.loads(msg)
            if d.get("id") == me:
                if "error" in d:
                    raise RuntimeError(f"{method}: {d['error']}")
                return d.get("result", {})
            self.events.append(d)

    async def wait_event(self, name: str, timeout: float = 30.0):
        t0 = time.monotonic()
        while True:
            for i, e in enumerate(self.events):
                if e.get("method") == name:
                    del self.events[: i + 1]
                    return e
            left = timeout - (time.monotonic() - t0)
            if left <= 0:
                return None
            try:
                msg = await asyncio.wait_for(self.ws.read_message(), left)
            except asyncio.TimeoutError:
                return None
            if msg is not None:
                self.events.append(json.loads(msg))

    async def eval(self, expr: str, promise: bool = False):
        r = await self.call("Runtime.evaluate", expression=expr, awaitPromise=promise,
                            returnByValue=True)
        return r.get("result", {}).get("value")

    async def shoot(self, url: str, width: int, height: int = 900):
        await self.call("Emulation.clearDeviceMetricsOverride")
        await self.call("Emulation.setDeviceMetricsOverride", width=width, height=height,
                        deviceScaleFactor=1, mobile=width < 600)
        self.events.clear()
        await self.call("Page.navigate", url=url)
        await self.wait_event("Page.loadEventFired")
        await self.eval(WAIT_MATH, promise=True)
        await asyncio.sleep(0.3)
        # the theme may scroll the window sideways (scrolling the active toc entry
        # into view): shoot from the top left corner
        await self.eval("window.scrollTo(0, 0)")
        m = json.loads(await self.eval(MEASURE))
        for k in ("cut", "scrolls"):   # a label cut inside a surrogate pair: repair it
            m[k] = [x.encode("utf-16", "surrogatepass").decode("utf-16", "replace")
                    for x in m[k]]
        shot = await self.call("Page.captureScreenshot", format="png", captureBeyondViewport=True,
                               clip={"x": 0, "y": 0, "width": width, "height": m["height"],
                                     "scale": 1})
        return m, shot["data"]

    def close(self):
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        shutil.rmtree(self.profile, ignore_errors=True)


def toc_pages() -> list[str]:
    sys.path.insert(0, str(BOOK))
    from check_html import toc_files

    return toc_files(BOOK)


def tiles(png_b64: str, out: Path, stem: str, tile: int) -> list[Path]:
    import base64

    from PIL import Image

    im = Image.open(io.BytesIO(base64.b64decode(png_b64)))
    paths = []
    for k, top in enumerate(range(0, im.height, tile), 1):
        p = out / f"{stem}-{k}.png"
        im.crop((0, top, im.width, min(im.height, top + tile))).save(p)
        paths.append(p)
    return paths


async def run(a) -> int:
    out = Path(a.outdir)
    out.mkdir(parents=True, exist_ok=True)
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if not chromium:
        print("screenshots: chromium is not installed (apt-get install -y chromium)",
              file=sys.stderr)
        return 2
    html = Path(a.html)
    pages = a.pages.split(",") if a.pages else toc_pages()
    missing = [p for p in pages if not (html / f"{p}.html").is_file()]
    if missing:
        print(f"screenshots: not built: {missing} (run book/build.sh)", file=sys.stderr)
        return 2
    br = Browser(chromium)
    lines, bad = [], 0
    try:
        await br.start()
        # one width at a time: after a phone-width (mobile) emulation Chromium keeps
        # a wider layout viewport for the next desktop-width page
        for w in (int(x) for x in a.widths.split(",")):
            for p in pages:
                m, png = await br.shoot((html / f"{p}.html").as_uri(), w)
                files = tiles(png, out, f"{p.replace('/', '--')}-{w}", a.tile)
                wide = m["page_width"] > m["window"] + 1
                bad += len(m["cut"]) + wide
                head = (f"{p} @ {w} px: {m['height']} px high, {len(files)} tile(s); "
                        f"{len(m['cut'])} cut, {len(m['scrolls'])} scroll"
                        + (f"; PAGE WIDER THAN THE WINDOW ({m['page_width']} px)"
                           if wide else ""))
                print(head, flush=True)
                lines.append(head)
                lines += [f"    cut: {x}" for x in m["cut"]]
                if a.verbose:
                    lines += [f"    scrolls: {x}" for x in m["scrolls"]]
    finally:
        br.close()
    (out / "report.txt").write_text("\n".join(lines) + "\n")
    print("\n".join(x for x in lines if x.startswith("    ")))
    print(f"screenshots: {out}/ ; report: {out / 'report.txt'}")
    return 1 if (a.check and bad) else 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("outdir")
    ap.add_argument("--pages", default="", help="comma-separated page names (default: the toc)")
    ap.add_argument("--widths", default="1280,390")
    ap.add_argument("--html", default=str(HTML), help="the built book (default: book/_build/html)")
    ap.add_argument("--tile", type=int, default=1800, help="tile height in px")
    ap.add_argument("--check", action="store_true", help="exit 1 if anything is cut")
    ap.add_argument("-v", "--verbose", action="store_true", help="list what scrolls too")
    a = ap.parse_args(argv)
    os.environ.setdefault("PYTHONDONTWRITEBYTECODE", "1")
    return asyncio.run(run(a))


if __name__ == "__main__":
    sys.exit(main())
