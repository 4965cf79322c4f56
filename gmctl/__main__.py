from gmctl.cli.main import main

main()
