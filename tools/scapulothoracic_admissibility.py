"""How far the model's scapula can follow the default motion's rhythm, and which contact sphere stops it.

Computes the feasible paths of the built-in synthetic flexion (Ludewig 2009 rhythm) three times: with
both medial-border contact spheres keeping the scapula on the thorax ellipsoid (as the study does),
with only TS, and with none. It prints, at chosen humerothoracic elevations, the scapular upward
rotation reached (ISB, deg), the landmark residuals of the scapula (mm) and each sphere's gap from the
ellipsoid (mm; < 0 = penetration, where a sphere is not constraining the IK).

Usage::

    python tools/scapulothoracic_admissibility.py [--elevations 60 90 120 150]

Measured (2026-12-12, default model): at 90° with both spheres TS 31 / AI 38 mm and 9° of upward
rotation; without the AI sphere 3 / 4 mm and 20° — the AI sphere against the Seth thorax ellipsoid is
what limits the scapula (README, "Current state of the science").
"""

from __future__ import annotations

import argparse

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from shoulder_drake.model import build_model
from shoulder_drake.motion import synthetic_target_motion


def admissibility_table(model, elevations_deg, contact_spheres) -> list[str]:
    """Rows of the report for one choice of constraining spheres."""
    motion = synthetic_target_motion(model, contact_spheres=contact_spheres)
    elevation = np.degrees(motion.flexion)
    upward = np.degrees(motion.angles["scapular_upward_rotation"])
    label = "all spheres" if contact_spheres is None else ("no sphere" if not contact_spheres else
                                                           "only " + ", ".join(contact_spheres))
    rows = []
    for target in elevations_deg:
        k = int(np.argmin(np.abs(elevation - target)))
        residual = {n: motion.paths.residual[n][k] * 1e3 for n in ("AA", "TS", "AI")}
        gaps = motion.paths.gaps[k] * 1e3
        rows.append(f"{label:12s} {elevation[k]:6.1f}° upward rotation {upward[k]:5.1f}°  residual AA {residual['AA']:5.1f}"
                    f" TS {residual['TS']:5.1f} AI {residual['AI']:5.1f} mm  gaps TS {gaps[0]:6.1f} AI {gaps[1]:6.1f} mm")
    return rows


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--elevations", type=float, nargs="+", default=[60.0, 90.0, 120.0, 150.0],
                        help="humerothoracic elevations to report (deg)")
    args = parser.parse_args(argv)
    model = build_model(DiagramBuilder())
    for spheres in (None, ("TS",), ()):
        for row in admissibility_table(model, args.elevations, spheres):
            print(row)


if __name__ == "__main__":
    main()
