"""synthetic_video package."""

__all__: list[str] = []
