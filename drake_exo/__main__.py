from drake_exo.cli import main

raise SystemExit(main())
