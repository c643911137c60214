"""A numba cache locator for a cache that is only read: the image's, compiled at build into
NUMBA_CACHE_DIR. numba's own locator insists that the directory be writable (it writes a
temporary file there first), so on a read-only root filesystem it gave up at import.

Selected by NUMBA_CACHE_LOCATOR_CLASSES=service.numba_cache.ReadOnlyCacheLocator (the image
sets it). The kernels must have been compiled for the CPU that runs them (the build's): a
kernel missing from the cache would be compiled and its save would fail on the read-only
directory; point NUMBA_CACHE_DIR at a writable path and unset the locator on such a host."""

from __future__ import annotations

import os

from numba.core.caching import UserProvidedCacheLocator


class ReadOnlyCacheLocator(UserProvidedCacheLocator):
    def ensure_cache_path(self) -> None:
        path = self.get_cache_path()
        if not os.path.isdir(path):
            raise OSError(f"no numba cache at {path}")
