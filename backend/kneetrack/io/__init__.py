"""Readers and writers. Algorithm modules never import from here.

One module per logger format, each ending with its ``READERS`` declaration (:mod:`.reader`);
:mod:`.registry` lists them and detects a file's format; :mod:`.loaders` reads a sensor or a
recording through them (``load_recording(files, ReadOptions(...))``, :mod:`.options`)."""
