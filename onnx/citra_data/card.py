"""Markdown tables for DATA.md from a manifest (between the markers
<!-- counts:begin --> and <!-- counts:end -->)."""
from __future__ import annotations

import json
from pathlib import Path

BEGIN, END = "<!-- counts:begin -->", "<!-- counts:end -->"


def tables(manifest: dict) -> str:
    m = manifest
    seg = m["segments"]
    lines = [f"Generated in **{m['generation_seconds']:.0f} s** with {m['processes']} processes "
             f"(simulation phase {m['simulation_phase_seconds']:.0f} s). Totals: "
             + ", ".join(f"{k} **{v:,}**" for k, v in sorted(m["totals"].items())) + " segments.", ""]
    lines.append("Dropped candidate segments (counted, not stored):")
    lines.append("")
    lines.append("| split | candidates | kept | jump/teleport | collision | box overlap |")
    lines.append("|---|---:|---:|---:|---:|---:|")
    for sp in ("train", "val", "ood"):
        d = m["drops"].get(sp, {})
        lines.append(f"| {sp} | {d.get('candidates', 0):,} | {m['totals'].get(sp, 0):,} | {d.get('jump', 0):,} | "
                     f"{d.get('collision', 0):,} | {d.get('overlap', 0):,} |")
    lines += ["", "| location | category | role | lane km | lights | train | val | ood | map |",
              "|---|---|---|---:|---:|---:|---:|---:|---|"]
    for name, info in sorted(m["locations"].items(), key=lambda kv: (kv[1]["role"], kv[1]["category"], kv[0])):
        if not info.get("ok"):
            continue
        c = [seg.get(s, {}).get(name, 0) for s in ("train", "val", "ood")]
        lines.append(f"| {name} | {info['category']} | {info['role']} | {info.get('lane_km', 0):.1f} | "
                     f"{info.get('lights', 0)} | {c[0]:,} | {c[1]:,} | {c[2]:,} | `{info['map']}` |")
    failed = [(n, i) for n, i in sorted(m["locations"].items()) if not i.get("ok")]
    if failed:
        lines += ["", "Maps that failed to convert (not used):", ""]
        for n, i in failed:
            lines.append(f"- `{n}`: {i['error']}")
    bad = [r for r in m["runs"] if not r["ok"]]
    if bad:
        lines += ["", "Runs that failed:", ""] + [f"- {r['location']} {r['split']} run{r['run']}: {r['error'][:120]}" for r in bad]
    return "\n".join(lines)


def update(card: Path, manifest_path: Path) -> None:
    m = json.loads(Path(manifest_path).read_text())
    text = Path(card).read_text()
    i, j = text.index(BEGIN) + len(BEGIN), text.index(END)
    Path(card).write_text(text[:i] + "\n" + tables(m) + "\n" + text[j:])
