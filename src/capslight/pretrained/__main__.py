import sys

from capslight.pretrained import main

sys.exit(main())
