"""Facts of the data that several layers share (imported by the math core, so: plain values only)."""

DT = 0.1001  # SinD's sample period (s): the default time step of every stage
# Where each raw format keeps its tracks: SinD's recording folders hold one such file; every file of
# an xy folder is a recording, and every ``.txt`` file of an ETH/UCY folder.
RAW_TRACK_FILE = {"sind": "Ped_smoothed_tracks.csv", "xy": "", "ethucy": ".txt"}
