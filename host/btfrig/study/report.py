"""The study's report folder: one self-contained HTML page, report.json, the full-size PNGs.

    REPORT_DIR/
      index.html        renders, VDP maps with their colour scale, the table of figure 5.9;
                        every image inlined (data: URIs), so the page stands alone
      report.json       the figures, the chosen database, the scene, the timings
      render-NAME.png   the displayed render of each database (NAME: btf, btf-a, ..., truth)
      vdp-NAME.png      the VDP probability map against the pre-scan, in the colour scale
      truth-vdp-NAME.png  (with a ground truth) the map against the truth
      colour-scale.png

The folder appears whole or not at all: everything is written into a hidden sibling
folder (each file through `btfrig.atomic_file`), which is then renamed to REPORT_DIR.
"""

from __future__ import annotations

import html
import json
import os
import shutil
import tempfile
from pathlib import Path

from btfrig.atomic_file import fsync_dir, write_atomic

from . import images
from .candidates import StudyError

REPORT_JSON = "report.json"
REPORT_HTML = "index.html"
FORMAT = "btfrig-study/1"


def check_out(out: Path) -> None:
    """Refuse a report folder that exists (a report is never overwritten) or cannot be made."""
    if out.exists():
        raise StudyError(f"report folder {out} exists: give another --out (a report is never overwritten)")
    if not out.parent.is_dir():
        raise StudyError(f"report folder {out}: its parent folder {out.parent} does not exist")


def slug(name: str) -> str:
    return name.lower()


def report_dict(result) -> dict:
    chosen = result.chosen_database()
    return {"format": FORMAT, "dataset": result.dataset, "truth": result.truth, "rig": result.rig,
            "scene": result.scene, "threshold": result.threshold, "match_tolerance_deg": result.tolerance_deg,
            "statistic": "share of the surface's pixels with VDP detection probability > 0.75 (thesis §6.2.1)",
            "chosen": {"name": chosen.name, "product": chosen.product, "light_scheme": chosen.light_scheme,
                       "view_scheme": chosen.view_scheme, "texture_shape": list(chosen.texture_shape),
                       "captures": chosen.captures, "saved_time_s": round(chosen.saved_time_s, 3),
                       "texture_factor": result.databases[0].texture_shape[0] // chosen.texture_shape[0]},
            "databases": [d.as_dict() for d in result.databases],
            "images": image_names(result),
            "timings_s": {k: round(v, 3) for k, v in result.timings_s.items()},
            "search": result.search}


def image_names(result) -> dict:
    out = {"renders": {n: f"render-{slug(n)}.png" for n in result.renders},
           "vdp": {n: f"vdp-{slug(n)}.png" for n in result.probability_maps},
           "colour_scale": "colour-scale.png"}
    if result.truth_maps:
        out["truth_vdp"] = {n: f"truth-vdp-{slug(n)}.png" for n in result.truth_maps}
    return out


def _pictures(result) -> dict[str, bytes]:
    names = image_names(result)
    files = {names["renders"][n]: images.png(rgb) for n, rgb in result.renders.items()}
    files.update({names["vdp"][n]: images.png(images.probability_colours(p, result.mask))
                  for n, p in result.probability_maps.items()})
    for n, p in result.truth_maps.items():
        files[names["truth_vdp"][n]] = images.png(images.probability_colours(p, result.mask))
    files[names["colour_scale"]] = images.png(images.colour_scale())
    files.update(result.search_files)
    return files


def _fmt(value, digits: int = 4) -> str:
    if value is None:
        return "–"
    if isinstance(value, float) and value != value:
        return "n/a"
    return f"{value:.{digits}f}" if isinstance(value, float) else html.escape(str(value))


def _minutes(seconds: float) -> str:
    return f"{seconds / 3600:.2f} h" if abs(seconds) >= 3600 else f"{seconds / 60:.1f} min"


def _table(result) -> str:
    rows = []
    for d in result.databases:
        f = d.figures
        mark = "chosen" if d.name == result.chosen else ("passes" if d.passes else "visible")
        rows.append(
            f"<tr class='{mark}'><td>{html.escape(d.name)}</td><td>{html.escape(d.light_scheme)} × "
            f"{html.escape(d.view_scheme)}</td><td>{d.texture_shape[0]}×{d.texture_shape[1]}</td><td>{d.captures}</td>"
            f"<td>{d.captured}</td><td>{d.reconstructed}</td><td>{_fmt(f.get('vdp_p75_share'))}</td>"
            f"<td>{_fmt(f.get('vdp_p95_share'))}</td><td>{_fmt(f.get('vabiqm_p75_share'))}</td>"
            f"<td>{_fmt(f.get('ssim'))}</td><td>{_minutes(d.acquisition_time_s)}</td><td>{_minutes(d.saved_time_s)}</td>"
            + (f"<td>{_fmt((d.truth_figures or {}).get('vdp_p75_share'))}</td>"
               f"<td>{_fmt((d.truth_figures or {}).get('ssim'))}</td>" if result.truth_maps else "")
            + f"<td>{mark}</td></tr>")
    truth_head = "<th>VDP share vs truth</th><th>SSIM vs truth</th>" if result.truth_maps else ""
    return ("<table><thead><tr><th>database</th><th>lights × views</th><th>texture</th><th>captures</th>"
            "<th>held by the pre-scan</th><th>reconstructed</th><th>VDP share P&gt;0.75</th><th>P&gt;0.95</th>"
            "<th>VABIQM share</th><th>SSIM</th><th>acquisition</th><th>saved</th>" + truth_head +
            "<th></th></tr></thead><tbody>" + "".join(rows) + "</tbody></table>")


def _figure(title: str, png_bytes: bytes, link: str, css: str = "") -> str:
    return (f"<figure class='{css}'><a href='{link}'><img alt='{html.escape(title)}' src='{images.data_uri(png_bytes)}'>"
            f"</a><figcaption>{html.escape(title)}</figcaption></figure>")


def _html(result, files: dict[str, bytes]) -> str:
    names = image_names(result)
    small = {n: images.png(images.thumbnail(rgb)) for n, rgb in result.renders.items()}
    chosen = result.chosen_database()
    pairs = []
    for n in result.probability_maps:
        vdp_small = images.png(images.thumbnail(images.probability_colours(result.probability_maps[n], result.mask)))
        pairs.append("<div class='row'>" + _figure(f"{n}", small[n], names["renders"][n])
                     + _figure(f"VDP: BTF against {n}", vdp_small, names["vdp"][n], "map") + "</div>")
    truth = ""
    if result.truth_maps:
        parts = [_figure("ground truth", small["truth"], names["renders"]["truth"])]
        for n, p in result.truth_maps.items():
            parts.append(_figure(f"VDP: truth against {n}",
                                 images.png(images.thumbnail(images.probability_colours(p, result.mask))),
                                 names["truth_vdp"][n], "map"))
        truth = "<h2>Against the ground truth</h2><div class='row'>" + "".join(parts) + "</div>"
    scale = (f"<div class='scale'><span>P = 0</span><img alt='colour scale' src='{images.data_uri(files[names['colour_scale']])}'>"
             "<span>P = 1</span> (grey: off the sample)</div>")
    verdict = (f"<p class='verdict'>Chosen: <b>{html.escape(chosen.name)}</b> ({html.escape(chosen.light_scheme)} × "
               f"{html.escape(chosen.view_scheme)}, {chosen.texture_shape[0]}×{chosen.texture_shape[1]} texels, "
               f"{chosen.captures} captures), the smallest database whose VDP share stays under "
               f"{result.threshold:.2%}; it saves {_minutes(chosen.saved_time_s)} of acquisition against the "
               f"pre-scan's sampling. Plan it with <code>btfrig plan --from-study REPORT_DIR</code>.</p>")
    scene = html.escape(json.dumps(result.scene))
    timing = ", ".join(f"{k} {v:.1f}" for k, v in result.timings_s.items())
    search = _search_html(result)
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>btfrig sampling study: {html.escape(Path(result.dataset).name)}</title>
<style>
body {{ font-family: sans-serif; margin: 1.5em; color: #222; }}
table {{ border-collapse: collapse; margin: 1em 0; }}
td, th {{ border: 1px solid #bbb; padding: 0.25em 0.5em; text-align: right; }}
td:first-child, td:nth-child(2) {{ text-align: left; }}
tr.chosen {{ background: #d8f0d8; font-weight: bold; }} tr.visible {{ color: #933; }}
.row {{ display: flex; gap: 1em; flex-wrap: wrap; }} figure {{ margin: 0.5em 0; }}
figure img {{ max-width: 46vw; height: auto; display: block; }} figcaption {{ font-size: 0.9em; }}
.scale img {{ vertical-align: middle; height: 18px; width: 256px; margin: 0 0.5em; }}
.verdict {{ font-size: 1.1em; }} code {{ background: #eee; padding: 0 0.2em; }}
</style></head><body>
<h1>Sampling study of {html.escape(result.dataset)}</h1>
{verdict}
<p>Statistic: the share of the sample's pixels whose VDP detection probability exceeds 0.75 (thesis §6.2.1,
figure 5.9), viewing distance 0.7 m on a 24-inch 1920 × 1080 screen. A reduced direction pair the pre-scan holds
(light and view both within {result.tolerance_deg}°) is its image; any other is interpolated from the pre-scan.</p>
{_table(result)}
{scale}
<h2>Renders and VDP maps</h2>
<div class='row'>{_figure("BTF (the pre-scan)", small["BTF"], names["renders"]["BTF"])}</div>
{"".join(pairs)}
{truth}
{search}
<h2>Scene and timings</h2><p><code>{scene}</code></p><p>seconds: {html.escape(timing)}</p>
<p>Rig: {html.escape(result.rig)}</p>
</body></html>
"""


def _search_html(result) -> str:
    from .search import curve_svg

    found = result.search
    if not found:
        return ""
    rows = "".join(f"<tr><td>{c['captures']}</td><td>{_fmt(c['vdp_p75_share'])}</td><td>"
                   f"{html.escape(c['removed']['kind'] + ' ' + str(c['removed']['index'])) if c['removed'] else 'none'}"
                   "</td></tr>" for c in found["curve"])
    return (f"<h2>Search: directions removed one at a time</h2><p>Kept {found['lights']} lights × {found['views']} "
            f"views = {found['captures']} captures, VDP share {found['vdp_p75_share']:.4f}; stopped: "
            f"{html.escape(found['stopped'])} ({found['evaluations']} renders, {found['seconds']} s). Plan it with "
            f"<code>btfrig plan --scheme REPORT_DIR/search-lights.yaml:REPORT_DIR/search-views.yaml</code>.</p>"
            f"{curve_svg(found['curve'], result.threshold)}<table><thead><tr><th>captures</th><th>VDP share</th>"
            f"<th>removed</th></tr></thead><tbody>{rows}</tbody></table>")


def write_report(result, out: str | Path) -> Path:
    """Write the report folder `out` whole (it must not exist); returns it."""
    out = Path(out)
    check_out(out)
    files = _pictures(result)
    work = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".part", dir=out.parent))
    try:
        for name, data in files.items():
            write_atomic(work / name, data)
        write_atomic(work / REPORT_HTML, _html(result, files).encode("utf-8"))
        write_atomic(work / REPORT_JSON, (json.dumps(report_dict(result), indent=1) + "\n").encode("utf-8"))
        os.chmod(work, 0o755)
        os.rename(work, out)  # refuses (ENOTEMPTY) if a report appeared there meanwhile
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    fsync_dir(out.parent)
    return out


def load_report(folder: str | Path) -> dict:
    """report.json of a report folder; StudyError (one line) if it is not a study report."""
    path = Path(folder) / REPORT_JSON
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise StudyError(f"{folder}: no {REPORT_JSON}: not a study report folder (btfrig study ... --out FOLDER)") from None
    except (OSError, ValueError) as exc:
        raise StudyError(f"{path}: cannot be read as a study report ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT or "chosen" not in data:
        raise StudyError(f"{path}: not a {FORMAT} report")
    return data
