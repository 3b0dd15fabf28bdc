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
