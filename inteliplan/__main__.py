from inteliplan.cli import main

raise SystemExit(main())
