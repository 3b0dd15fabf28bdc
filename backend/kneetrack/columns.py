"""Column names of kneetrack's native CSV format, defined once."""

TIME = "t"
SEGMENTS = ("thigh", "shank")
AXES = ("x", "y", "z")

NATIVE_COLUMNS: tuple[str, ...] = (TIME,) + tuple(
    f"{seg}_{kind}_{ax}" for seg in SEGMENTS for kind in ("acc", "gyr") for ax in AXES
)

ANGLE_COLUMNS: tuple[str, str] = (TIME, "knee_flexion_deg")


def segment_columns(segment: str, kind: str) -> list[str]:
    """Names of the three columns of one sensor quantity, e.g. ('thigh', 'acc')."""
    return [f"{segment}_{kind}_{ax}" for ax in AXES]


# The native bilateral CSV (docs/formats.md): t, then each leg's thigh and shank, left first.
LEGS = ("left", "right")
BILATERAL_COLUMNS: tuple[str, ...] = (TIME,) + tuple(
    f"{leg}_{c}" for leg in LEGS for c in NATIVE_COLUMNS[1:]
)

BILATERAL_ANGLE_COLUMNS: tuple[str, str, str] = (TIME, "knee_flexion_left_deg", "knee_flexion_right_deg")


def leg_columns(leg: str) -> list[str]:
    """The 12 sensor columns of one leg in a bilateral CSV, in the one-leg file's order."""
    return [f"{leg}_{c}" for c in NATIVE_COLUMNS[1:]]
