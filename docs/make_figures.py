"""Regenerate docs/figures/*.png, their manifest, and the numbers quoted in docs/figures.md.

Run from the repository root: ``.venv/bin/python docs/make_figures.py`` (or ``make figures``).
``docs/figures/manifest.json`` records the hash of the drawing code (``mansoc/io/plots.py``),
of each PNG, and each run's status and iterations; ``tests/io/test_plots.py`` fails when the
drawing code changed since, a PNG is not the one recorded, or a run no longer ends as recorded.
"""

from __future__ import annotations

import hashlib
import json
import math
import shutil
import tempfile
from pathlib import Path

from mansoc import experiment

ROOT = Path(__file__).resolve().parent.parent
FIGURES = [
    "fig4_single_contact",
    "fig5_two_sites",
    "fig6_index_isotropic",
    "fig7_index_load",
    "fig8_index_thumb",
    "fig9_two_fingers_3d",
    "fig10_four_fingers",
]
SCENARIOS = ["hold", "rotate"]  # docs/scenarios.md
MANIFEST = ROOT / "docs" / "figures" / "manifest.json"


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def main() -> None:
    out = ROOT / "docs" / "figures"
    out.mkdir(exist_ok=True)
    manifest: dict[str, object] = {
        "drawn_by": sha256(ROOT / "mansoc" / "io" / "plots.py"),
        "figures": {},
    }
    entries: dict[str, object] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in FIGURES + SCENARIOS:
            exp = experiment.load(ROOT / "configs" / f"{name}.yaml", progress=False)
            start = experiment.evaluate(exp)
            r = experiment.run(exp, Path(tmp) / name, experiment.RunOptions(hardware="none"))
            assert r.figure is not None
            shutil.copy(r.figure, out / f"{name}.png")
            s = r.summary
            entries[name] = {
                "png_sha256": sha256(out / f"{name}.png"),
                "status": s["status"],
                "iterations": s["iterations"],
            }
            if name in SCENARIOS:
                continue
            contacts = ", ".join(
                f"{c['name']} u {math.degrees(c['u']):.1f}° v {c['v']:.3f}".replace("-", "−")
                for c in s["contacts"]
            )
            fingers = ", ".join(
                f"{f['name']} {f0['index']:.2e} → {f['index']:.2e}"
                for f0, f in zip(start["fingers"], s["fingers"], strict=True)
            )
            scale = s["task_scale_final"]
            print(
                f"| {name} | {s['status']} | {s['error_initial']:.4g} → {s['error_final']:.4g} | "
                f"{'-' if scale is None else f'{scale:.3g}'} | {s['iterations']} | "
                f"{s['conditioning_s']:.2f} s | {contacts} | {fingers or '-'} |"
            )

    manifest["figures"] = entries
    MANIFEST.write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
