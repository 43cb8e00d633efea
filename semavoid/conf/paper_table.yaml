# semavoid-paper-table: one of the paper's tables in its layout (Markdown), the paper's numbers beside semavoid's.
# semavoid-paper-table table=hpatches results=OUT      # OUT: a semavoid-eval output folder
# The options, their types and defaults are PaperTableConfig (semavoid/cli/paper_table.py); --help lists them.
defaults:
  - paper_table_schema
  - override hydra/help: tool
  - override hydra/job_logging: stderr
  - _self_

hydra:
  help:
    app_name: semavoid-paper-table
    header: |
      semavoid-paper-table: one of the paper's tables (Markdown) with the paper's numbers beside semavoid's.
        semavoid-paper-table table=hpatches results=OUT
        semavoid-paper-table table=imc 'results=[OUT,OUT_S]' +methods.Misanthrope_s=misanthrope-scratch
      table: fig2 | avoidance (Fig. 2), table1 | yolo, table2 | reid (privacy), table3 | hpatches, table4 | imc,
             table5 | wildslam (relpose);
      results: a semavoid-eval output folder (comparison.json / results.json) or a list of them;
      +methods.PAPER=LABEL: the semavoid label of a paper method whose name differs (repeatable);
      output: also write the table to this file.
  # nothing is written but `output`
  run:
    dir: .
  output_subdir: null
