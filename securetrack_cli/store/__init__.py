"""Result files and the cache: provenance, atomic writes and checksums (:mod:`.common`),
the slice cache and its locks (:mod:`.cache`), one module per HDF5 group (:mod:`.sweep`,
:mod:`.simulate`, :mod:`.optimize`, :mod:`.robust`) and one writer (:mod:`.save`)."""
