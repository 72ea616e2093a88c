import sys

from flume.cli import main

sys.exit(main())
