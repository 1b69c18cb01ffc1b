"""The report: `report` (reports/README.md and the README's marked blocks), `claims` (the claims
table), `studies` (the stored studies' tables), `figures` (drawing only: charts, heat maps,
galleries) and `tables` (Markdown)."""
