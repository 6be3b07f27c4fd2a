try:
    from inteliplan.cli import main
except KeyboardInterrupt:  # Ctrl-C before the CLI could take it
    raise SystemExit(130) from None

raise SystemExit(main())
