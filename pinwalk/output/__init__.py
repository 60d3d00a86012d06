"""What a run leaves behind: files (:mod:`.files`), figures (:mod:`.plots`) and the Meshcat
replay and live viewer (:mod:`.viewer`)."""
