"""`python -m sitl_plant ...` == `sitl-plant ...`."""
import sys

from .cli import main

sys.exit(main())
