"""Fault injection on the emulator's side of the firmware's HAL (docs/faults.md).

- :mod:`.model`: a catalogue entry's declarations and one scheduled fault (:class:`FaultSpec`);
- :mod:`.catalogue`: the registry, every target × kind with its parameters and reaction;
- :mod:`.table`: the ``fault`` scenario key (``[[fault]]`` tables, the ``--fault`` shorthand);
- :mod:`.hooks`, :mod:`.injectors`, :mod:`.runtime`: where faults act and how they are
  installed in a run (and applied live from a ground station);
- :mod:`.records`: summary.json's ``faults``; :mod:`.matrix`: the fault matrix;
  :mod:`.listing`: ``tasr-fil faults --list``.

This package imports nothing here: the scenario configuration reads :mod:`.model`,
:mod:`.catalogue` and :mod:`.table`, which import no run machinery.
"""
