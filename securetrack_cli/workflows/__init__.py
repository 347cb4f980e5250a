"""From a scenario to results: each command's work as a function that checks what the
scenario can mean, computes (in parallel, through the cache) and returns the data object
the store writes: :mod:`.sweep`, :mod:`.optimize`, :mod:`.simulate`, :mod:`.defences`;
with one cache-key recipe (:mod:`.keys`) and one way to run tasks (:mod:`.parallel`)."""
