"""Names of the supported input formats and reading defaults (no heavy imports: the CLI
builds its options from these before it knows whether it will read anything)."""

FORMATS: tuple[str, ...] = (
    "native", "xsens_dot", "mtmanager", "nilspod", "axivity", "ngimu", "apdm", "opensense_sto", "generic",
)
DEFAULT_MAX_GAP_S = 0.1  # longest gap (s) interpolated when putting two sensors on one time base
