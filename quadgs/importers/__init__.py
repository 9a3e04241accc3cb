"""Importers for hardware logs of other flight stacks, into one flight table.

:func:`quadgs.importers.detect.import_log` chooses the reader by the file's content (gzip
is looked through); :class:`quadgs.importers.table.FlightTable` is what every reader returns.
"""
