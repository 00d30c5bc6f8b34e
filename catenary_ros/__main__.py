"""`python -m catenary_ros ...`: the `catenary` command line."""
import sys

from catenary_ros.cli import main

sys.exit(main())
