"""Opaque beads through a recording: candidates, sub-pixel refinement, linking, the intruder window
tracker, every-bead detection.

- :mod:`flume.tracking.candidates`: grey levels and candidate discs in one frame;
- :mod:`flume.tracking.refine`: the sub-pixel centre of one bead (the scalar refinement);
- :mod:`flume.tracking.refine_batch`: the same fit on one bead in several frames at once;
- :mod:`flume.tracking.linking`: trackpy linking, search range, intruder selection;
- :mod:`flume.tracking.intruder`: the windowed tracker of one intruder through a recording;
- :mod:`flume.tracking.every_bead`: every opaque bead of a frame and of every frame, physical
  columns of the tracks.
"""
