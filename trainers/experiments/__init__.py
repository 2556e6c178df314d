"""One script per figure of the paper; each writes a PNG and the JSON of its numbers."""
