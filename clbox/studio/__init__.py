"""clbox studio: a local web page on the same engine (docs/studio.md)."""
