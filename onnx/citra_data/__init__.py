"""citra_data: training data pipeline for control-itra.

Simulated (SUMO) traffic at 10 Hz on real and generated road geometries, cut
into segments and stored as npz shards; loaders for real drone datasets
(INTERACTION, highD/inD/rounD formats) produce the same shards.
See onnx/DATA.md for the data card and the shard format.
"""

__version__ = "1.0.0"
DATASET_VERSION = "v2"
