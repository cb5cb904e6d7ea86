"""The outputs every layer writes: the results type and its CSV/JSON export and metrics, the loop's channels, output folders and the atomic writer, progress on a terminal."""
