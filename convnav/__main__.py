import sys

from convnav.cli import main

sys.exit(main())
