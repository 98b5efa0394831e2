"""The measurements behind the defaults of the repaired `ramf` (docs/ramf.md).

    python experiments/ramf_defaults.py [--seeds 50] [--known | --ml]

Each row turns one default of `ramf` back to the paper's reading (or to its
alternative) and reports mean ATE, mean aligned map RMSE and median pose NEES over the
seeds, on paper-sim1 and paper-sim2 at 360° and 180°.
"""

from __future__ import annotations

import argparse
import statistics

from paper_claim import scenario

import ramf

VARIANTS: dict[str, tuple[str, dict[str, object] | None]] = {
    "ramf (defaults)": ("ramf", None),
    "pose_floor = true (at re-entries)": ("ramf", {"pose_floor": True}),
    "pose_floor = true, gap 0 (every step)": ("ramf", {"pose_floor": True, "pose_floor_gap": 0}),
    "map_update = floor": ("ramf", {"map_update": "floor"}),
    "feedback = replace": ("ramf", {"feedback": "replace"}),
    "redraw_below = 0.5": ("ramf", {"redraw_below": 0.5}),
    "prediction = redraw": ("ramf", {"prediction": "redraw"}),
    "scan_split = alternate": ("ramf", {"scan_split": "alternate"}),
    "fusion = never": ("ramf", {"fusion": "never"}),
    "fusion_model = distances": ("ramf", {"fusion_model": "distances"}),
    "ramf-paper": ("ramf-paper", None),
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=50)
    p.add_argument("--ml", action="store_true", help="maximum-likelihood association")
    args = p.parse_args()
    known = not args.ml
    print(
        f"ramf {ramf.__version__}, {args.seeds} seeds, "
        f"{'known correspondences' if known else 'maximum-likelihood association'}\n"
    )
    header = (
        "| variant | "
        + " | ".join(f"Sim {sim} {fov}°" for fov in (360, 180) for sim in (1, 2))
        + " |"
    )
    print("ATE m / aligned map m / median NEES\n")
    print(header)
    print("| --- " * 5 + "|")
    scenarios = {
        (sim, fov): [scenario(sim, seed, fov) for seed in range(args.seeds)]
        for fov in (360, 180)
        for sim in (1, 2)
    }
    for name, (estimator, options) in VARIANTS.items():
        cells = []
        for key, runs in scenarios.items():
            ms = [
                ramf.evaluate(
                    ramf.run(
                        s, estimator, seed=seed, known_correspondences=known, ramf_options=options
                    ),
                    s,
                )
                for seed, s in enumerate(runs)
            ]
            cells.append(
                f"{statistics.fmean(m['ate_rmse_m'] for m in ms):.2f} / "
                f"{statistics.fmean(m['map_rmse_aligned_m'] for m in ms):.2f} / "
                f"{statistics.median(m['nees_pose_median'] for m in ms):.3g}"
            )
            del key
        print(f"| {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
