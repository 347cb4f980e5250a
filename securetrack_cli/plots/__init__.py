"""Figures of the result files, one module per file kind: :mod:`.sweep`, :mod:`.simulate`,
:mod:`.optimize`, on the sizes, colours and helpers of :mod:`.style`. Pure drawing from
numpy arrays and stored data objects; the only modules that import matplotlib."""
