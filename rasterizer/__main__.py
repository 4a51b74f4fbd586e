import sys

from rasterizer.cli import main

sys.exit(main())
