"""Studies over the library: one walk end to end (:mod:`.runner`), the thesis benchmark
(:mod:`.reproduce`), multibody vs point mass (:mod:`.compare`), push-recovery maps
(:mod:`.sweep`), timings (:mod:`.bench`), the initial states they share (:mod:`.scenarios`) and
a recorder of a robot walk's controller inputs (:mod:`.recording`)."""
