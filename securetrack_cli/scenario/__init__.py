"""Scenario files: the key table (:mod:`.keys`), reading YAML safely (:mod:`.load`), the
checks of every section (:mod:`.reader`, :mod:`.sections`) and the one frozen
:class:`~.scenario.Scenario` every command and API function takes."""
