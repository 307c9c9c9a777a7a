"""Everything the operator touches: link, live estimation, recorder, analysis, app, CLI."""

from __future__ import annotations


def __getattr__(name: str) -> str:
    # importlib.metadata costs 30-110 ms, paid by every `eepp` start: read it when asked
    if name != "__version__":
        raise AttributeError(f"module 'gcs' has no attribute {name!r}")
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("eepp-gcs")
    except PackageNotFoundError:  # running from a source tree that was never installed
        return "0.0.0+unknown"
