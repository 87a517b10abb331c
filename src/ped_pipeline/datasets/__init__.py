"""Custom Kedro datasets (referenced by full path in catalog.yml)."""
