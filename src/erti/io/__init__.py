"""Reading and writing measurements: the 2020 ``.mat`` files and erti's HDF5 format."""
