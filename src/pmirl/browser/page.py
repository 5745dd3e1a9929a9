"""Write the study browser: one self-contained HTML file (data, script, style and figures
inside; no server, no network; it opens from disk).

The data of :func:`pmirl.browser.collect.collect` go into a ``<script type="application/json">``
block (``<`` escaped, so no text in the data can end the block); the script
(:data:`pmirl.browser._script.SCRIPT`) draws everything with SVG when the page loads.
"""

from __future__ import annotations

import html
import json
from pathlib import Path

from pmirl.atomic import atomic_write_text
from pmirl.browser._script import SCRIPT
from pmirl.browser._style import STYLE

REPORT_NAME = "report.html"
SIZE_LIMIT_BYTES = 10_000_000
"""The page should stay under this (the four-subject study is far below it)."""

BODY = """
<header>
  <h1 id="title"></h1>
  <p id="meta" class="meta"></p>
  <nav><a href="#browser">Trials</a> · <a href="#parameters">Parameters</a> ·
    <a href="#comparison">Agents (Table 4.2)</a> · <a href="#importance">Module importance</a> ·
    <a href="#figures">Figures</a> · <a href="#notes">Notes</a></nav>
</header>
<section id="browser">
  <h2>Trials</h2>
  <div class="controls">
    <label>Subject <select id="subject"></select></label>
    <label>Task <select id="task"></select></label>
    <label>Trial <select id="trial"></select></label>
    <label><input type="checkbox" id="show-modular" checked> modular agent</label>
    <label><input type="checkbox" id="show-reflex"> Reflex agent</label>
    <label>ring p(human) below
      <input type="number" id="threshold" value="0.05" min="0" max="1" step="0.01"></label>
  </div>
  <div class="browser-body">
    <div class="scene-box">
      <svg id="scene" xmlns="http://www.w3.org/2000/svg" preserveAspectRatio="xMidYMid meet">
      </svg>
      <p class="legend"><span class="key human"></span> human
        <span class="key modular"></span> modular agent (fitted, softmax)
        <span class="key reflex"></span> Reflex (greedy)
        <span class="key path"></span> path
        <span class="dot target"></span> target <span class="dot obstacle"></span> obstacle
        <span class="dot low"></span> p(human) below the threshold
        (faded objects: already taken)</p>
    </div>
    <div id="decision-panel">
      <div class="stepper">
        <button id="prev" title="previous decision (←)">◀</button>
        <input type="range" id="step" min="0" max="0" value="0">
        <button id="next" title="next decision (→)">▶</button>
        <button id="next-low" title="next ringed decision">next ringed ▶▶</button>
      </div>
      <p id="decision-info"></p>
      <svg id="probs" viewBox="0 0 300 150" xmlns="http://www.w3.org/2000/svg"></svg>
      <p class="caption">Action probabilities (eq. 2.3); the human's action is dark, the
        dashed line is chance. Below: each module's Q (eq. 2.2, normalised rewards); the policy
        is softmax(eta · sum).</p>
      <table id="qtable" class="data"></table>
    </div>
  </div>
  <p id="trial-info" class="meta"></p>
</section>
<section id="parameters">
  <h2>Parameters</h2>
  <p class="caption">Normalised rewards r (|r| sum to 1) and discounts γ per fit, with Wald
    intervals (delta method; one-sided at a bound).</p>
  <svg id="param-plot" xmlns="http://www.w3.org/2000/svg"></svg>
  <div id="param-table"></div>
</section>
<section id="comparison">
  <h2>Agents (Table 4.2)</h2>
  <p class="caption">Angular difference between the human's and the agent's action and the
    log likelihood of the human's actions, in sample and cross-validated over trials.</p>
  <div id="comparison-table"></div>
</section>
<section id="importance">
  <h2>Module importance</h2>
  <p class="caption">Cross-validated log likelihood lost when the module is removed and the
    model refitted.</p>
  <div id="importance-table"></div>
</section>
<section id="figures"><h2>Figures</h2><div id="figure-list"></div></section>
<section id="notes"><h2>Notes</h2><ul id="note-list"></ul></section>
"""


def json_for_html(value) -> str:
    """``value`` as JSON that is safe inside a ``<script>`` element (``<``, ``>``, ``&`` and
    the line separators escaped; ``JSON.parse`` restores them); NaN and infinities as
    ``null`` (JSON has neither)."""
    text = _dumps(value)
    for char, escape in (("<", "\\u003c"), (">", "\\u003e"), ("&", "\\u0026")):
        text = text.replace(char, escape)
    return text.replace("\u2028", "\\u2028").replace("\u2029", "\\u2029")


def _dumps(value) -> str:
    """Compact JSON of ``value`` with NaN and infinities as ``null`` (the text ``json.dumps``
    gives of ``value`` with them replaced by None). A part without them is written by
    ``json`` in one call (the C encoder); only the containers that hold one are taken apart,
    so a page's hundreds of thousands of numbers are not visited one call each in Python."""
    try:
        return json.dumps(value, separators=(",", ":"), allow_nan=False)
    except ValueError:  # a NaN or an infinity somewhere inside
        pass
    if isinstance(value, float):
        return "null"
    if isinstance(value, dict):
        items = (_key(k) + _dumps(v) for k, v in value.items())
        return "{" + ",".join(items) + "}"
    if isinstance(value, list | tuple):
        return "[" + ",".join(_dumps(v) for v in value) + "]"
    raise TypeError(f"not JSON: {type(value).__name__}")


def _key(key) -> str:
    """A dict key as ``json.dumps`` writes it, with its colon."""
    return json.dumps({key: 0}, separators=(",", ":"))[1:-2]


def render(content: dict) -> str:
    """The whole page for the collected ``content``."""
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>{html.escape(content.get('title', 'pmirl study'))}</title>\n"
        '<link rel="icon" href="data:,">\n'
        f"<style>{STYLE}</style>\n</head>\n<body>\n{BODY}\n"
        '<script type="application/json" id="pmirl-data">'
        f"{json_for_html(content)}</script>\n"
        f"<script>{SCRIPT}</script>\n</body>\n</html>\n"
    )


def write_page(content: dict, path: str | Path) -> Path:
    """Write the page atomically (:func:`pmirl.atomic.atomic_write_text`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(path, render(content))


def write_report(
    out_dir: str | Path,
    data: str | Path | None = None,
    path: str | Path | None = None,
    progress: bool = False,
    **options,
) -> Path:
    """Gather the results in ``out_dir`` and write the study browser, ``out_dir/report.html``.

    Args:
        out_dir: the output folder of ``pmirl demo``, ``fit``, ``evaluate`` or ``reproduce``.
        data: the data the results were computed from, where they do not record it.
        path: where to write the page (default ``out_dir/report.html``).
        progress: show a progress bar (stderr).
        **options: the settings of :func:`pmirl.browser.collect.collect`: ``seed`` (of the
            modular agent's walks), ``intervals``, ``walks``, and ``drop_first`` /
            ``drop_last`` (the cut-offs of reading the data; default the thesis's 5 and 15).

    Returns:
        The page's path.

    Raises:
        ValueError: no results in ``out_dir``, or no data for them.
    """
    from pmirl.browser.collect import collect
    from pmirl.report import progress as progress_bar

    out_dir = Path(out_dir)
    with progress_bar(1, "study browser", enabled=progress) as advance:
        content = collect(out_dir, data=data, advance=advance, **options)
    return write_page(content, Path(path) if path else out_dir / REPORT_NAME)
