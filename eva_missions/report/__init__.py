"""Mission reports: ``report.json`` (the record) and, from it, pictures and HTML."""
