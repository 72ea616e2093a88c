"""Opaque beads through a recording: detection in one frame, linking, the intruder window tracker,
every-bead detection.

- :mod:`flume.tracking.detection`: candidates and sub-pixel refinement of opaque beads in one frame;
- :mod:`flume.tracking.linking`: trackpy linking, search range, intruder selection;
- :mod:`flume.tracking.intruder`: the windowed tracker of one intruder through a recording;
- :mod:`flume.tracking.every_bead`: every opaque bead in every frame, physical columns of the tracks.
"""
