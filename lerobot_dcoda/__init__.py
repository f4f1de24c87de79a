"""lerobot-dcoda: D-CODA data augmentation for bimanual LeRobot datasets."""

__version__ = "0.1.0"
