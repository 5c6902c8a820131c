"""The prepared robots (``python -m gpd_viz robot prepare``), installed as package data ``gpd_viz.robots``
beside ``gpd_viz.scenes``, whose example scenes name them as ``../robots/NAME``."""
