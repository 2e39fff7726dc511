"""``python -m v2w_cli ...`` is ``v2w ...`` (the form ``torchrun -m v2w_cli train ...`` launches)."""

import sys

from v2w_cli.main import main

sys.exit(main())
