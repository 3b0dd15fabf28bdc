"""The relative sign of the calibration from the motion on real recordings: which rule decided it,
by what margin, the confidence, the knee-centre lever arms the sign test fitted (where the knee
lies along each segment's long axis from its sensor), and how much better the knee fits between
the sensors as labelled than the other way round. No reference is used: on every pair of one leg
the sign is the one that gives the right angle (accuracy_real.py for the gaittoolbox walk).

    python benchmarks/sign_test_real.py [--shared ../shared]

Pairs: the gaittoolbox S02 walk (4 pairs of one leg, and each thigh with the other leg's shank,
which is no knee), the scikit-kinematics walk, the two imt (Movella DOT) recordings, the
opensim-core Xsens MTw pair (placement undocumented). Needs ../shared (not redistributable).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from kneetrack.estimators.fusion.motion_calibration import calibrate_from_motion
from kneetrack.io.loaders import read_recording

sys.path.insert(0, str(Path(__file__).parent))
from accuracy_real import PAIRS


def pairs(shared: Path) -> list[tuple[str, Path, Path, str]]:
    g = shared / "data" / "real" / "gaittoolbox-S02-walk"
    walk = lambda i: g / f"S02-Trial-Walk-1-000_{i}.txt"
    u = shared / "data" / "unlabelled"
    mt = shared / "data" / "formats" / "xsens_mtmanager_txt"
    return [(f"gaittoolbox {side}, {where}", walk(th), walk(sh), side) for side, th, sh, where in PAIRS] + [
        ("gaittoolbox right thigh, left shank (no knee)", walk("00B40C3C"), walk("00B40BA5"), "right"),
        ("gaittoolbox left thigh, right shank (no knee)", walk("00B40C45"), walk("00B40C35"), "left"),
        ("scikit-kinematics walk", u / "scikit-kinematics-walking" / "walking_xsens_upperLeg.txt",
         u / "scikit-kinematics-walking" / "walking_xsens_lowerLeg.txt", "right"),
        ("imt knee_tracking1 (Movella DOT)", u / "imt-knee_tracking1" / "femur.csv", u / "imt-knee_tracking1" / "tibia.csv",
         "right"),
        ("imt knee_tracking2 (Movella DOT)", u / "imt-knee_tracking2" / "femur.csv", u / "imt-knee_tracking2" / "tibia.csv",
         "right"),
        ("opensim MTw pair", mt / "MT_012005D6_031-000_00B4227B.txt", mt / "MT_012005D6_031-000_00B421AF.txt", "right"),
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", default=str(Path(__file__).resolve().parents[1].parent / "shared"))
    shared = Path(ap.parse_args().shared)
    if not (shared / "data" / "real").is_dir():
        sys.exit(f"{shared / 'data'} not found: this benchmark needs the (non-redistributable) real recordings.")
    print("Relative sign of the calibration from the motion on real recordings (no reference used). Lever arms: "
          "the knee centre along each segment's long axis from its sensor (negative: below). Roles margin: how much "
          "better the knee fits between the sensors as labelled than swapped.\n")
    print("| pair | sign rule | sign margin | confidence | knee from the thigh sensor m | knee from the shank sensor m "
          "| roles margin |")
    print("|---|---|---|---|---|---|---|")
    for name, thigh, shank, side in pairs(shared):
        rec, _ = read_recording(thigh=str(thigh), shank=str(shank), side=side)
        q = calibrate_from_motion(rec).quality
        d_thigh, d_shank = q["knee_lever_arm_m"]
        print(f"| {name} | {q['axis_sign_rule']} | {q['axis_sign_margin']:.2f} | {q['confidence']:.2f} "
              f"({q['confidence_label']}) | {d_thigh:+.2f} | {d_shank:+.2f} | {q['sensor_roles_margin']:+.2f} |")


if __name__ == "__main__":
    main()
