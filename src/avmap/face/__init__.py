"""A parametric face: 50 markers at MPEG-4 FDPs moved by a coarticulated model of eight lip
articulators. The demo corpus speaks with it; the renders and the Rhubarb shape prototypes
draw with it.

- :mod:`avmap.face.articulation`: the articulators, the phoneme classes' targets and their
  coarticulation;
- :mod:`avmap.face.markers`: the markers' neutral positions and how the articulators move them.
"""
