import sys

from labrig.cli.main import main

sys.exit(main())
