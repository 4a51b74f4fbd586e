"""``python -m rasterizer``: the command line (see ``rasterizer.cli``)."""
from rasterizer.cli import console_main

console_main()
