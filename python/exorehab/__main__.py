from exorehab.cli import main

main()
