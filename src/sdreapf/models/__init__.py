"""Robot models: the interface (:mod:`.base`) and the bundled robots."""
