"""The dataset stage: expert demonstrations as Minari datasets.

* :mod:`~dmloco_algos.data.spec`: :class:`CollectionSpec`, what a collection records;
* :mod:`~dmloco_algos.data.collection`: recording episodes (clean, DART, DAgger) on the evaluation loop;
* :mod:`~dmloco_algos.data.phase_alignment`: expert labels at a driver's gait phase (DAgger);
* :mod:`~dmloco_algos.data.minari_io`: dataset ids, the episode format, writing, loading, provenance;
* :mod:`~dmloco_algos.data.cli`: ``dmloco collect``.
"""
