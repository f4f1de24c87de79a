"""Datasets in (reading LeRobot datasets) and out (recording, writing, provenance)."""
