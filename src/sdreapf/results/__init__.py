"""What a run leaves behind: the results folder (:mod:`.files`), its summary (:mod:`.summary`), the metrics (:mod:`.metrics`)."""
