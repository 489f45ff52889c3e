from dnpr.cli import main

raise SystemExit(main())
