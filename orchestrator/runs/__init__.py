"""One run and its directory: ``run_scenario`` (:mod:`.run`), the table of result files
(:mod:`.files`), the directory written completely or not at all (:mod:`.directory`) and who owns
it (:mod:`.ownership`), the CSV writers (:mod:`.csv_files`), what every column holds (:mod:`.fields`) and the
``datapackage.json`` made from it (:mod:`.datapackage`), the summary statistics
(:mod:`.statistics`) and the verdict (:mod:`.verdict`), ``run.json``'s metadata
(:mod:`.metadata`, :mod:`.provenance`), interrupts (:mod:`.signals`) and the paper's figures
(:mod:`.figures`)."""
