import sys

from mjforce.cli import main

sys.exit(main())
