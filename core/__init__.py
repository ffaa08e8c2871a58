"""hardprobe: explore hardness and geometry by active touch (Drake-free core)."""
