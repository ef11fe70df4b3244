"""skincli's benchmark suite: ``make bench`` runs ``bench/run.py``. Not a test: it
measures and reports, and asserts nothing about speed."""
