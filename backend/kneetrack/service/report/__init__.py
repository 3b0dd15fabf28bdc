"""The session report (a PDF a coach hands an athlete) and the session's tables (CSV, .xlsx).

* ``content.py``: what the report and the tables say, read with the functions the routes use
  (crud's public schemas, results.py), so every number is the API's;
* ``tables.py``: the stride/repetition table and the per-recording (per-bout) summary as
  DataFrames, CSV and an .xlsx workbook;
* ``figures.py``: the figures (matplotlib, SVG: vector in the PDF);
* ``pdf.py``: the pages (fpdf2);
* ``jobs.py``: the report as a background job, its files and its state (``reports/`` in the data folder).
"""
