"""Exit codes of every command line (``python -m gpd_viz``, ``app.py``)."""

EXIT_OK = 0
EXIT_PROBLEM = 1  # the command ran and found a problem (e.g. invalid problems)
EXIT_USAGE = 2  # bad input: unreadable file, bad option, missing checkpoint
EXIT_INTERRUPTED = 130  # Ctrl-C
