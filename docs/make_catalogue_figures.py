"""Draw docs/figures/catalogue/: fig10's approach sphere and fig4's basin map (docs/catalogue.md).

Runs the two sweeps the page describes (fig10 at level 2 × 4 rolls, fig4's 72 × 9 basin map,
about a minute on two cores) into a temporary directory and draws them with
``mansoc catalogue plot``'s code.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from mansoc.experiment.catalogue import Sweep, sweep
from mansoc.io.atlas import plot_catalogue

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "docs" / "figures" / "catalogue"


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    workers = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as tmp:
        for name, spec, picture in (
            ("fig10_sphere", Sweep(ROOT / "configs/fig10_four_fingers.yaml", 2, 4), "sphere"),
            (
                "fig4_basins",
                Sweep(ROOT / "configs/fig4_single_contact.yaml", basins=(72, 9)),
                "basins",
            ),
        ):
            directory = Path(tmp) / name
            sweep(spec, directory, workers=workers)
            plot_catalogue(directory)
            shutil.copy(directory / f"{picture}.png", OUT / f"{name}.png")
            print(OUT / f"{name}.png")


if __name__ == "__main__":
    main()
