import sys

from linkcad.cli.main import main

sys.exit(main())
