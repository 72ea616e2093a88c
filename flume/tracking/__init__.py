"""Opaque beads through a recording: candidates, sub-pixel refinement, linking, the intruder window
tracker, every-bead detection.

- :mod:`flume.tracking.candidates`: grey levels and candidate discs in one frame;
- :mod:`flume.tracking.refine`: the sub-pixel centre of one bead (the scalar refinement);
- :mod:`flume.tracking.refine_batch`: the same fit on one bead in several frames at once;
- :mod:`flume.tracking.linking`: trackpy linking, search range, intruder selection;
- :mod:`flume.tracking.intruder`: the windowed tracker of one intruder through a recording;
- :mod:`flume.tracking.every_bead`: every opaque bead of a frame and of every frame, physical
  columns of the tracks;
- :mod:`flume.tracking.tracks`: :func:`measure_tracks`, the tracks of a recording in one call
  (intruder or every bead), what the ``track`` stage calls.
"""

from flume._lazy import attach

# the public face, imported on first access (see flume._lazy)
__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "DETECTION_COLUMNS": "candidates",
        "IntruderTracker": "intruder",
        "Levels": "candidates",
        "MODES": "tracks",
        "RayGeometry": "refine",
        "TRACK_COLUMNS": "every_bead",
        "TrackResult": "tracks",
        "detect_all": "every_bead",
        "detect_opaque_beads": "every_bead",
        "estimate_levels": "candidates",
        "find_disc_cores": "candidates",
        "link_detections": "linking",
        "measure_tracks": "tracks",
        "refine_bead": "refine",
        "refine_beads_batch": "refine_batch",
        "search_range_for": "linking",
        "select_intruder": "linking",
        "to_physical": "every_bead",
        "track_intruder": "intruder",
    },
)
