"""gmctl.store: the HDF5 memory of gmctl, one immutable file per generation and experience batch.

Layout (see :mod:`gmctl.store.layout` and ``schemas/gmctl.store.v1.json``)::

    STORE/generations/gen-000000.h5   manifold samples, GMM, forest R, stats; written once
    STORE/experiences/<batch>.h5      immutable experience batches, one per writing process
    STORE/rstar/rstar-000001.h5       R* models, versioned, with the batches they saw
    STORE/cache/<key>.h5              derived data (HFTS hierarchies); may be deleted at any time
    $GMCTL_CACHE/<key>.h5             the same, shared by stores (SharedCache), if set
    STORE/LOCK                        writer lock (dream, train), holder pid/command inside

Typical use::

    store = Store("store")
    parent = store.latest_generation()            # readers take no lock
    with store.lock(timeout=60):                  # dream / train
        store.write_generation(GenerationData(..., parent=parent.index if parent else -1))
    store.add_experiences({"joints": J, "object": "box", "code": C})   # no lock: own file
    pending = store.pending_batches()
"""

from gmctl.store.atomic import write_h5_atomic
from gmctl.store.cache import CacheEntry, SharedCache
from gmctl.store.describe import describe_file, describe_store
from gmctl.store.experiences import ExperienceBatch, Experiences
from gmctl.store.generations import Generation, GenerationData, GenerationInfo
from gmctl.store.h5io import content_digest, open_checked
from gmctl.store.lock import WriterLock
from gmctl.store.rstar import RStarModel
from gmctl.store.store import Store
from gmctl.store.verify import Problem, VerifyReport, verify_store

__all__ = [
    "Store", "GenerationData", "GenerationInfo", "Generation", "ExperienceBatch", "Experiences",
    "RStarModel", "CacheEntry", "SharedCache", "WriterLock", "VerifyReport", "Problem", "verify_store",
    "describe_store", "describe_file", "content_digest", "open_checked", "write_h5_atomic",
]
