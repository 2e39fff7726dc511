"""Demonstration data: the in-memory :class:`Episode`, HDF5 files in LIBERO's
robomimic-style layout (:mod:`.hdf5`), the expert recorder (:mod:`.collect`) and
the regime-aware dataset builder (:mod:`.builder`) every trainer goes through.

Submodules are imported on use so ``import v2w_envs.data`` needs neither h5py
nor a simulator.
"""

from v2w_envs.data.episode import Episode

__all__ = ["Episode"]
