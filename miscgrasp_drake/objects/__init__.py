"""Object import and cache, object-set registry, embedded procedural set, EGAD metrics."""

from .assets import (
    DEFAULT_DENSITY,
    DEFAULT_FRICTION,
    DecompositionParams,
    ObjectAsset,
    ObjectImportError,
    default_cache_dir,
    import_object,
)
from .egad import shape_complexity
from .registry import ObjectEntry, ObjectSet, list_object_sets, load_object_set

__all__ = [
    "DEFAULT_DENSITY",
    "DEFAULT_FRICTION",
    "DecompositionParams",
    "ObjectAsset",
    "ObjectEntry",
    "ObjectImportError",
    "ObjectSet",
    "default_cache_dir",
    "import_object",
    "list_object_sets",
    "load_object_set",
    "shape_complexity",
]
