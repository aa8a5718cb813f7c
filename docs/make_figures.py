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

import yaml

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
# The same scenarios executed on the embedded hand proxies (docs/scenarios.md): name, config,
# the hand proxy, and hold's duration on it (s). A run on a proxy is real time on a shared
# machine, so one that fails is run again (at most ATTEMPTS times) and the manifest says how many
# it took.
PROXY_SCENARIOS = [
    ("hold_kinematic", "hold", "kinematic", 5.0),
    ("hold_mujoco", "hold", "mujoco", 10.0),
    ("rotate_kinematic", "rotate", "kinematic", None),
    ("rotate_mujoco", "rotate", "mujoco", None),
]
ATTEMPTS = 8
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

        for name, config, sim, duration in PROXY_SCENARIOS:
            entries[name] = _on_proxy(Path(tmp), out, name, config, sim, duration)

    manifest["figures"] = entries
    MANIFEST.write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")


def _on_proxy(
    tmp: Path, out: Path, name: str, config: str, sim: str, duration: float | None
) -> dict[str, object]:
    """Run ``config`` on the embedded hand proxy ``sim`` (until it completes, at most
    :data:`ATTEMPTS` times) and keep its figure."""
    cfg = yaml.safe_load((ROOT / "configs" / f"{config}.yaml").read_text())
    if duration is not None:
        cfg["actuation"]["duration_s"] = duration
    path = tmp / f"{name}.yaml"
    path.write_text(yaml.safe_dump(cfg))
    outcomes: list[str] = []
    for attempt in range(1, ATTEMPTS + 1):
        exp = experiment.load(path, progress=False)
        options = experiment.RunOptions(hardware="embedded", simulation=sim)
        r = experiment.run(exp, tmp / f"{name}-{attempt}", options)
        s = r.summary
        outcomes.append(s["status"])
        if s["status"] == "completed" or attempt == ATTEMPTS:
            break
    assert r.figure is not None
    shutil.copy(r.figure, out / f"{name}.png")
    sensed = s.get("sensed")
    act = s.get("actuation") or {}
    print(
        f"| {name} | {s['status']} | {len(outcomes)} ({', '.join(outcomes)}) | "
        f"{len(act.get('replacements', []))} | "
        f"{'-' if not sensed else round(sensed['object_rotation_deg'], 1)} | "
        f"{'-' if not sensed else round(sensed['height_loss_mm'], 2)} | {s['wall_s']:.0f} s |"
    )
    return {
        "png_sha256": sha256(out / f"{name}.png"),
        "status": s["status"],
        "iterations": s["iterations"],
        "attempts": outcomes,
        "sensed": sensed,
    }


if __name__ == "__main__":
    main()
