"""The knee-angle estimators: ``paper`` (Jakob et al. 2013) and ``fusion`` (the default)."""
