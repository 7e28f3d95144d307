"""Datasets, frame sources and transforms."""

#: The dataset layouts ``wasr synth`` writes (:func:`.synthetic.writers.write_layout`); named here so that
#: the command line lists them without importing NumPy.
SYNTH_LAYOUTS = ("mastr", "mods", "lars", "video", "rosbag")
