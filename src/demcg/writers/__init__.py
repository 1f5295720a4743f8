"""Output writers: VTK XML (:mod:`.vtk`), CSV (:mod:`.csv`); every write is atomic (:mod:`.atomic`)."""
