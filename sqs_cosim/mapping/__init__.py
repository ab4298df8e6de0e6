"""Any plant FMU (or SSP system) seen through a mapping file: the file, its check against the
FMU, the start values and the first-step check, the frame and unit conventions, MappedPlant."""
