"""Regenerate docs/figures/*.png and the numbers quoted in docs/figures.md.

Run from the repository root: ``.venv/bin/python docs/make_figures.py``.
"""

from __future__ import annotations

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


def main() -> None:
    out = ROOT / "docs" / "figures"
    out.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for name in FIGURES:
            exp = experiment.load(ROOT / "configs" / f"{name}.yaml", progress=False)
            start = experiment.evaluate(exp)
            r = experiment.run(exp, Path(tmp) / name, experiment.RunOptions(hardware="none"))
            assert r.figure is not None
            shutil.copy(r.figure, out / f"{name}.png")
            s = r.summary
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


if __name__ == "__main__":
    main()
