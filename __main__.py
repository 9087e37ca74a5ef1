from ltmem.cli import main

raise SystemExit(main())
