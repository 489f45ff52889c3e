from dnpr.cli import main

main()
