import sys

try:
    from portsim.cli import main
except KeyboardInterrupt:  # Ctrl-C while the modules load: nothing has started
    print("portsim: interrupted; nothing written", file=sys.stderr)
    sys.exit(130)

sys.exit(main())
